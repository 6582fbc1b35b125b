"""pfcompare's Hydra sweeper: resume decided before launching (see :mod:`eval.sweeper`)."""
