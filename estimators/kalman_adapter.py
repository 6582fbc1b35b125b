"""What the EKF and UKF adapters share around their private filterpy object."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from estimators.base import FloatArray, Snapshot, StepOutput
from estimators.covariance import repair_covariance
from estimators.gaussian import check_covariance, nis_of, within_gate
from models.base import MeasurementModel, MotionModel, StateSpace


class FilterpyAdapter:
    """What the EKF and UKF adapters share around their private filterpy object ``_kf``.

    Subclasses (dataclasses) provide ``motion``, ``measurement``, ``_kf``, a ``_repaired`` flag
    that :meth:`_checked` raises when a covariance had to be repaired during the current step,
    and the filter-specific :meth:`predict` and :meth:`update_row`; :meth:`step` is shared.
    """

    #: Name used in error messages ("ekf", "ukf").
    label: ClassVar[str] = "kalman"
    motion: MotionModel
    measurement: MeasurementModel
    _kf: Any
    _repaired: bool

    def predict(self, dt: float, control: FloatArray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def update_row(self, row: FloatArray, redraw: bool = False) -> float:  # pragma: no cover
        """One sequential update; ``redraw``: not the step's first update (UKF sigma points)."""
        raise NotImplementedError

    def step(self, dt: float, control: FloatArray, measurement: FloatArray) -> StepOutput:
        """Predict, then update with each row inside the measurement model's gate."""
        self._repaired = False
        self.predict(dt, control)
        rows = np.asarray(measurement, dtype=np.float64)
        log_lik = float("nan")
        used = 0
        nis = 0.0
        if len(rows):
            log_lik = 0.0
            for row in np.atleast_2d(rows):
                if not within_gate(self.measurement, row, self.x, self.P):
                    continue  # an outlier by the measurement model's gate (gate_nis)
                log_lik += self.update_row(row, redraw=used > 0)
                nis += nis_of(np.asarray(self._kf.y), np.asarray(self._kf.S))
                used += 1
            if used == 0:
                log_lik = float("nan")
        check_covariance(self.P, self.label)
        return StepOutput(
            mean=self.x.copy(),
            cov=self.P.copy(),
            updated=used > 0,
            log_likelihood=log_lik,
            recovered=self._repaired,
            nis=nis if used else float("nan"),
            nis_dof=used * self.measurement.dim,
        )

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
