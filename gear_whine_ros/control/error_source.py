"""The FxLMS's error samples from the rig's sample rows: the error signal's column, or
for a virtual signal its estimate from other columns (contract.error_signals)."""

from __future__ import annotations

import numpy as np

from gear_whine_ros.contract.error_signals import SIGNALS
from gear_whine_ros.control.mesh_force_estimator import MeshForceEstimator


class ErrorSource:
    """Error samples, block by block, from kernel rows (physics.kernel's layout, no time
    column); a virtual signal's estimator keeps its state from block to block."""

    def __init__(self, error_signal: str, params: object) -> None:
        """params: the rig's (physics.parameters.RigParameters, or a bag's /rig/config)."""
        self.signal = SIGNALS[error_signal]
        self.estimator = (MeshForceEstimator.of_rig(params) if self.signal.virtual
                          else None)

    def of_rows(self, rows: np.ndarray) -> np.ndarray:
        """The error of each row (consecutive rows: the estimator runs on)."""
        if self.estimator is None:
            return rows[:, self.signal.row]
        gear, pinion = self.signal.inputs
        return self.estimator.series(rows[:, gear], rows[:, pinion])
