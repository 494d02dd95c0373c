"""Stop criteria of the servo: thresholds on ||t|| and theta (thesis table 7.1).

Table 7.1 pairs each gain with a threshold: lambda_inf 0.02 -> 1 mm / 1 deg,
0.07 -> 4 mm / 3 deg, 0.1 -> 6 mm / 8 deg; section 7.1 (5 DOF) needed 11 mm / 14 deg.
"""

from __future__ import annotations

import math

import numpy as np

from servo.config import StopConfig

#: (translation [m], rotation [rad]) of thesis table 7.1, keyed by lambda_inf.
TABLE_7_1: dict[float, StopConfig] = {
    0.02: StopConfig(0.001, math.radians(1.0)),
    0.07: StopConfig(0.004, math.radians(3.0)),
    0.1: StopConfig(0.006, math.radians(8.0)),
}


def error_norms(e: np.ndarray) -> tuple[float, float]:
    """``(||t|| [m], theta [rad])`` of a (6,) PBVS error ``(t, theta u)``."""
    e = np.asarray(e, dtype=float).reshape(6)
    return float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))


def within(e: np.ndarray, config: StopConfig) -> bool:
    """True when ``||t|| < translation`` and ``theta < rotation``."""
    t_norm, theta = error_norms(e)
    return t_norm < config.translation and theta < config.rotation


class ConvergenceMonitor:
    """Declares convergence after ``hold_ticks`` consecutive errors inside the thresholds."""

    def __init__(self, config: StopConfig | None = None) -> None:
        self.config = config or StopConfig()
        self.count = 0

    def reset(self) -> None:
        """Forget the streak."""
        self.count = 0

    def update(self, e: np.ndarray) -> bool:
        """Feed this tick's error; True once converged."""
        self.count = self.count + 1 if within(e, self.config) else 0
        return self.count >= self.config.hold_ticks
