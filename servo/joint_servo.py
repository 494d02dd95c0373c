"""Joint-space visual servo (eq. 2.13), one non-blocking step per control tick.

.. math::

    \\dot q = -\\lambda(\\|J^\\# e\\|_\\infty)\\, J^\\# e
              + \\lambda\\, e_1(0)\\, e^{-\\mu (t - t_0)} + P\\, g

then the hard joint-limit clamp and a uniform scaling so that no ``|qdot_i|`` exceeds
``velocity_fraction * vmax_i``. ``J#`` is the damped least-squares inverse of the task
Jacobian, ``e1(0) = J# e`` at the first step after :meth:`JointServo.reset` (ViSP's
``computeControlLaw(t)``), ``P`` the classical or the large projector and ``g`` the
joint-limit avoidance. ``t`` is simulation time [s]; the class never reads a clock.

The servo is model-agnostic: it receives ``e`` (k,), ``J`` (k, n) and the joint positions
``q`` (n,). :mod:`servo.hand_servo` builds them for the hand PBVS from the kinematic model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.model import KinematicModel
from servo.config import JointServoConfig
from servo.errors import ServoError
from servo.gain import AdaptiveGain, continuity_term
from servo.joint_limits import clamp_to_position_limits, joint_limit_avoidance
from servo.linalg import classical_projector, damped_pinv, large_projector, saturation_scale


@dataclass(frozen=True)
class JointStepInfo:
    """What one step computed, for logging and leaf feedback."""

    gain: float  # lambda [1/s]
    sigma_min: float  # smallest singular value of J
    damping: float  # rho of the damped inverse
    scale: float  # velocity saturation factor in (0, 1]
    clamped: tuple[int, ...]  # joints stopped at a position limit
    secondary: np.ndarray  # (n,) P g [rad/s]
    elapsed: float  # [s] since the task started


class JointServo:
    """``step(e, J, q, t) -> qdot`` for one task; :meth:`reset` when a new task starts."""

    def __init__(
        self,
        config: JointServoConfig,
        lower: np.ndarray,
        upper: np.ndarray,
        vmax: np.ndarray,
    ) -> None:
        self.config = config
        self.lower = np.asarray(lower, dtype=float)  # [rad or m]
        self.upper = np.asarray(upper, dtype=float)
        self.vmax = np.asarray(vmax, dtype=float) * config.velocity_fraction  # [rad/s or m/s]
        n = len(config.joints)
        if not (self.lower.shape == self.upper.shape == self.vmax.shape == (n,)):
            raise ServoError(
                f"joint limits must have {n} entries for {config.joints}, got "
                f"{self.lower.shape}, {self.upper.shape}, {self.vmax.shape}"
            )
        if np.any(self.vmax <= 0) or not np.all(np.isfinite(self.vmax)):
            raise ServoError(f"every servoed joint needs a finite vmax > 0, got {vmax}")
        self.gain = AdaptiveGain(config.gain)
        if not self.gain.is_positive:
            raise ServoError(
                f"the gain {config.gain} turns non-positive for ||J+e||_inf >= "
                f"{self.gain.zero_crossing:.4g}: the servo would diverge (use semantics "
                "'monotone' or lambda_0 >= lambda_inf)"
            )
        self._t0: float | None = None
        self._e1_0: np.ndarray | None = None
        self.last: JointStepInfo | None = None

    @classmethod
    def from_model(cls, model: KinematicModel, config: JointServoConfig) -> JointServo:
        """A servo whose limits are the model's for ``config.joints``."""
        lower, upper, vmax = model.limits(config.joints)
        return cls(config, lower, upper, vmax)

    @property
    def joints(self) -> tuple[str, ...]:
        """Joint names, in the order of ``q`` and ``qdot``."""
        return self.config.joints

    def reset(self) -> None:
        """Forget the task start (the next step is ``t0`` and refreshes ``e1(0)``)."""
        self._t0 = None
        self._e1_0 = None
        self.last = None

    def step(self, e: np.ndarray, J: np.ndarray, q: np.ndarray, t: float) -> np.ndarray:
        """(n,) joint velocities [rad/s; m/s, rad/s for base DOF] for this tick.

        ``e`` (k,) task error, ``J`` (k, n) task Jacobian ``de/dt = J qdot``, ``q`` (n,)
        joint positions, ``t`` simulation time [s].
        """
        cfg = self.config
        n = len(self.joints)
        e = np.asarray(e, dtype=float).reshape(-1)
        J = np.asarray(J, dtype=float)
        q = np.asarray(q, dtype=float).reshape(-1)
        if J.shape != (e.size, n) or q.shape != (n,):
            raise ServoError(
                f"shapes: e {e.shape}, J {J.shape}, q {q.shape}; expected J ({e.size}, {n})"
            )
        if not (np.all(np.isfinite(e)) and np.all(np.isfinite(J)) and np.all(np.isfinite(q))):
            raise ServoError("non-finite error, Jacobian or joint positions")

        inv = damped_pinv(J, cfg.damping)
        e1 = inv.pinv @ e  # (n,) joint-space primary task
        lam = self.gain(e1)  # [1/s] on ||J# e||_inf, as ViSP
        if self._t0 is None or self._e1_0 is None or self._e1_0.shape != e1.shape:
            self._t0 = float(t)
            self._e1_0 = e1.copy()
        elapsed = float(t) - self._t0
        qdot1 = -lam * e1
        if cfg.continuity:
            qdot1 = qdot1 + continuity_term(lam, self._e1_0, elapsed, cfg.mu)

        if cfg.projector == "large":
            P = large_projector(J, e, inv.Vr, cfg.large_projector)
        else:
            P = classical_projector(inv.Vr, n)
        if cfg.joint_limits.enabled:
            q2 = joint_limit_avoidance(q, qdot1, self.lower, self.upper, P, cfg.joint_limits)
        else:
            q2 = np.zeros(n)
        qdot = qdot1 + q2

        qdot, clamped = clamp_to_position_limits(
            qdot, J, q, self.lower, self.upper, cfg.dt, cfg.joint_limits.hard_margin, cfg.damping
        )
        scale = saturation_scale(qdot, self.vmax)
        qdot = scale * qdot
        self.last = JointStepInfo(lam, inv.sigma_min, inv.damping, scale, clamped, q2, elapsed)
        return qdot
