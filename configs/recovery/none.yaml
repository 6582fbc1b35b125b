# No recovery: an update where every particle's weight vanishes (-inf/NaN) is dropped and the
# old weights are kept (the step is still counted in `recovered`/`recoveries`).
_target_: null   # no recovery strategy
name: none
