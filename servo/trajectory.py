"""Open-loop minimum-jerk joint trajectory (the arm raise of thesis figure 7.2, step 3).

.. math::

    q(t) = q_0 + \\Delta q\\, (10 s^3 - 15 s^4 + 6 s^5),\\qquad s = (t - t_0)/T \\in [0, 1]

has zero velocity and acceleration at both ends and peak speed ``1.875 |dq| / T`` at
``s = 1/2``. :meth:`MinJerkTrajectory.plan` picks the shortest ``T >= min_duration`` that
keeps every joint's peak speed under ``fraction * vmax``. Sampled on simulation time.

The project's one minimum-jerk profile (:func:`min_jerk`): the arm raise (:class:`ArmRaise`)
and the joint moves of :mod:`servo.ik` (the hand-into-view recovery to the same posture, the
lift, the hand-over postures) all play a :class:`MinJerkTrajectory`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from servo.config import ArmRaiseConfig
from servo.errors import ServoError

PEAK_SPEED_FACTOR = 1.875  # max of d/ds (10 s^3 - 15 s^4 + 6 s^5), at s = 1/2


def min_jerk(s: float) -> tuple[float, float, float]:
    """``(p, dp/ds, d2p/ds2)`` of ``p(s) = 10 s^3 - 15 s^4 + 6 s^5``, ``s`` clamped to [0, 1]."""
    s = min(max(float(s), 0.0), 1.0)
    return (
        10 * s**3 - 15 * s**4 + 6 * s**5,
        30 * s**2 - 60 * s**3 + 30 * s**4,
        60 * s - 180 * s**2 + 120 * s**3,
    )


class MinJerkTrajectory:
    """Minimum-jerk rest-to-rest motion from ``q0`` to ``qf`` over ``[t0, t0 + duration]``."""

    def __init__(self, q0: np.ndarray, qf: np.ndarray, t0: float, duration: float) -> None:
        self.q0 = np.asarray(q0, dtype=float).reshape(-1)
        self.qf = np.asarray(qf, dtype=float).reshape(-1)
        if self.q0.shape != self.qf.shape:
            raise ServoError(f"q0 {self.q0.shape} and qf {self.qf.shape} differ in shape")
        if not duration > 0:
            raise ServoError(f"duration must be > 0, got {duration}")
        self.t0 = float(t0)  # [s]
        self.duration = float(duration)  # [s]

    @classmethod
    def plan(
        cls,
        q0: np.ndarray,
        qf: np.ndarray,
        t0: float,
        vmax: np.ndarray,
        velocity_fraction: float = 1.0,
        min_duration: float = 0.0,
    ) -> MinJerkTrajectory:
        """Shortest trajectory with ``1.875 |dq_i| / T <= fraction * vmax_i`` and ``T >= min``."""
        dq = np.abs(np.asarray(qf, dtype=float) - np.asarray(q0, dtype=float))
        vlim = velocity_fraction * np.asarray(vmax, dtype=float)
        if np.any(vlim <= 0):
            raise ServoError(f"velocity limits must be > 0, got {vlim}")
        T = max(float(np.max(PEAK_SPEED_FACTOR * dq / vlim, initial=0.0)), min_duration, 1e-6)
        return cls(q0, qf, t0, T)

    def _profile(self, t: float) -> tuple[float, float, float]:
        return min_jerk((float(t) - self.t0) / self.duration)

    def position(self, t: float) -> np.ndarray:
        """(n,) q(t) [rad]."""
        return self.q0 + (self.qf - self.q0) * self._profile(t)[0]

    def velocity(self, t: float) -> np.ndarray:
        """(n,) dq/dt [rad/s] (zero outside the interval)."""
        return (self.qf - self.q0) * self._profile(t)[1] / self.duration

    def acceleration(self, t: float) -> np.ndarray:
        """(n,) d2q/dt2 [rad/s^2] (zero outside the interval)."""
        return (self.qf - self.q0) * self._profile(t)[2] / self.duration**2

    def done(self, t: float) -> bool:
        """True once ``t >= t0 + duration``."""
        return float(t) >= self.t0 + self.duration


class ArmRaise:
    """Joint velocity commands that follow a minimum-jerk move to the configured posture.

    ``command = qdot_ref(t) + kp (q_ref(t) - q_measured)``, clipped to the limits: the
    feed-forward is the open-loop motion, the small correction keeps a velocity-controlled
    joint on the reference. :meth:`start` once, then :meth:`command` every tick.
    """

    def __init__(self, config: ArmRaiseConfig | None = None) -> None:
        self.config = config or ArmRaiseConfig()
        self.joints: tuple[str, ...] = tuple(n for n, _ in self.config.posture)
        self.target = np.array([v for _, v in self.config.posture])
        self.trajectory: MinJerkTrajectory | None = None
        self._vmax = np.ones(len(self.joints))

    def start(self, positions: Mapping[str, float], t: float, vmax: Sequence[float]) -> None:
        """Plan from the measured positions at sim time ``t``; ``vmax`` in ``joints`` order."""
        missing = [j for j in self.joints if j not in positions]
        if missing:
            raise ServoError(f"joint positions missing for {missing}")
        q0 = np.array([positions[j] for j in self.joints], dtype=float)
        self._vmax = np.asarray(vmax, dtype=float)
        self.trajectory = MinJerkTrajectory.plan(
            q0,
            self.target,
            t,
            self._vmax,
            self.config.velocity_fraction,
            self.config.min_duration,
        )

    def command(self, t: float, positions: Mapping[str, float]) -> dict[str, float]:
        """Joint velocities [rad/s] for this tick."""
        if self.trajectory is None:
            raise ServoError("ArmRaise.command called before start")
        q = np.array([positions[j] for j in self.joints], dtype=float)
        v = self.trajectory.velocity(t) + self.config.kp * (self.trajectory.position(t) - q)
        v = np.clip(v, -self._vmax, self._vmax)
        return dict(zip(self.joints, (float(x) for x in v)))

    def done(self, t: float) -> bool:
        """True once the trajectory's time is over."""
        return self.trajectory is not None and self.trajectory.done(t)
