# Chiu's subtractive clustering on the weighted particles over the position (squared
# distances); the estimate is the first (strongest) cluster centre. Fast by default: grid-ranked
# candidates with exact potentials (estimators/extraction.py; `subtractive_exact` is the O(N^2)
# reference).
_target_: estimators.extraction.subtractive
name: subtractive
radius: 0.3        # m, Chiu's cluster radius r_a (kernel exp(-4 d^2 / r_a^2))
candidates: 64     # particles whose exact potential is evaluated
