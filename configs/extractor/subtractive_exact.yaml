# The exact O(N^2) subtractive clustering (the reference for `subtractive`; slow at large N).
_target_: estimators.extraction.subtractive_exact
name: subtractive_exact
radius: 0.3        # m, Chiu's cluster radius r_a
