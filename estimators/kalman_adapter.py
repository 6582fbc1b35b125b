"""What the EKF and UKF adapters share around their private filterpy object."""

from __future__ import annotations

from typing import Any

import numpy as np

from estimators.base import FloatArray, Snapshot
from estimators.covariance import repair_covariance
from models.base import MotionModel, StateSpace


class FilterpyAdapter:
    """What the EKF and UKF adapters share around their private filterpy object ``_kf``.

    Subclasses (dataclasses) provide ``motion`` and ``_kf`` and a ``_repaired`` flag that
    :meth:`_checked` raises when a covariance had to be repaired during the current step.
    """

    motion: MotionModel
    _kf: Any
    _repaired: bool

    @property
    def state_space(self) -> StateSpace:
        return self.motion.state_space

    @property
    def x(self) -> FloatArray:
        """The current state estimate ``(d,)``."""
        return np.asarray(self._kf.x, dtype=np.float64).reshape(-1)

    @property
    def P(self) -> FloatArray:
        """The current covariance ``(d, d)``."""
        return np.asarray(self._kf.P, dtype=np.float64)

    def _checked(self, p: FloatArray, what: str) -> FloatArray:
        """``p`` symmetrised and repaired if it lost positive definiteness (noted for the step)."""
        fix = repair_covariance(p, what=what)
        self._repaired = self._repaired or fix.repaired
        return fix.cov

    def snapshot(self) -> Snapshot:
        return Snapshot(mean=self.x.copy(), cov=self.P.copy())
