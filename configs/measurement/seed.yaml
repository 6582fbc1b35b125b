# The report's measurement model, eq. (3)-(4) (eq. 3 corrected for the stated frames).
_target_: models.measurement.SeedPylonMeasurement
name: seed
sigma: 0.1           # m, likelihood standard deviation per global axis
landmark: null       # [x, y]; null = the dataset's first landmark
