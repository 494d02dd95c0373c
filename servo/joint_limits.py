"""Joint limits: the avoidance secondary task and the hard position clamp.

Avoidance (after Marey and Chaumette 2010b, as in ViSP's
``vpServo::secondaryTaskJointLimitAvoidance``): joint ``i`` is free inside
``[q_l0_min, q_l0_max] = [qmin + rho D, qmax - rho D]`` (``D = qmax - qmin``). Beyond, while
the primary command ``qdot1_i`` drives it *towards* the near limit, the secondary task adds

.. math::

    \\dot q_2 \\mathrel{+}= -\\lambda_l(q_i)\\,(1 + \\lambda_{tune})
        \\frac{\\dot q_{1,i}}{(P g_i)_i}\\, P g_i

(``g_i`` the i-th unit vector, ``P`` the projector), whose i-th component is
``-lambda_l (1 + lambda_tune) qdot1_i``: fully active it cancels the primary motion of the
joint and reverses it a little, while the projector keeps the main task (its norm, for
the large projector) undisturbed. ``lambda_l`` is ViSP's sigmoid
``1 / (1 + exp(-12 (q - q_l0) / (q_l1 - q_l0) + 6))`` between ``q_l0`` and
``q_l1 = q_l0 +- rho rho1 D``, and 1 beyond. Unlike ViSP the term is not applied to a joint
already moving away from its limit (it would slow the escape).

The hard clamp is the guarantee when the projector has no room left (a 6-D task on five
joints): a joint that would pass ``limit - margin`` within one control period is stopped
there and the task is re-solved with the remaining joints (saturation in the null space).
"""

from __future__ import annotations

import math

import numpy as np

from servo.config import DampingConfig, JointLimitAvoidanceConfig
from servo.linalg import damped_pinv


def _sigmoid01(s: float) -> float:
    """ViSP's activation ``1 / (1 + exp(-12 s + 6))`` for s in [0, 1]."""
    return 1.0 / (1.0 + math.exp(-12.0 * s + 6.0))


def activation(
    q: float, lower: float, upper: float, config: JointLimitAvoidanceConfig
) -> tuple[float, int]:
    """``(lambda_l, side)``: activation in [0, 1] and +1 near ``upper`` / -1 near ``lower``."""
    if not (math.isfinite(lower) and math.isfinite(upper)) or upper <= lower:
        return 0.0, 0
    D = upper - lower
    l0_min, l0_max = lower + config.rho * D, upper - config.rho * D
    width = config.rho * config.rho1 * D
    if q > l0_max:
        if width <= 0 or q >= l0_max + width:
            return 1.0, 1
        return _sigmoid01((q - l0_max) / width), 1
    if q < l0_min:
        if width <= 0 or q <= l0_min - width:
            return 1.0, -1
        return _sigmoid01((l0_min - q) / width), -1
    return 0.0, 0


def joint_limit_avoidance(
    q: np.ndarray,
    qdot1: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    P: np.ndarray,
    config: JointLimitAvoidanceConfig | None = None,
) -> np.ndarray:
    """(n,) secondary joint velocity ``qdot_2`` [rad/s] keeping joints off their limits."""
    cfg = config or JointLimitAvoidanceConfig()
    n = len(q)
    q2 = np.zeros(n)
    for i in range(n):
        lam, side = activation(float(q[i]), float(lower[i]), float(upper[i]), cfg)
        if lam == 0.0 or side * qdot1[i] <= 0.0:
            continue
        Pg = P[:, i]
        d = float(Pg[i])  # (P g_i)_i >= 0 for a symmetric projector
        if d < 1e-6:
            continue  # the task needs this joint entirely: the hard clamp takes over
        q2 += -lam * (1.0 + cfg.lambda_tune) * (qdot1[i] / d) * Pg
    return q2


def velocity_bounds(
    q: np.ndarray, lower: np.ndarray, upper: np.ndarray, dt: float, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint velocity bounds [rad/s] that keep ``q + dt qdot`` inside ``limits -+ margin``.

    A joint already outside may only move back in (its outward bound is 0).
    """
    with np.errstate(invalid="ignore"):
        lo = np.where(np.isfinite(lower), np.minimum((lower + margin - q) / dt, 0.0), -np.inf)
        hi = np.where(np.isfinite(upper), np.maximum((upper - margin - q) / dt, 0.0), np.inf)
    return lo, hi


def clamp_to_position_limits(
    qdot: np.ndarray,
    J: np.ndarray,
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    dt: float,
    margin: float,
    damping: DampingConfig | None = None,
) -> tuple[np.ndarray, tuple[int, ...]]:
    """Stop joints at their limits and re-solve the task with the others.

    With ``S`` the clamped joints (velocity fixed to their bound) and ``F`` the free ones,

    .. math:: \\dot q_F = J_F^\\# (J \\dot q_d - J_S \\dot q_S) + (I - J_F^\\# J_F) \\dot q_{d,F}

    keeps the task velocity ``J qdot_d`` as well as the free joints allow. Returns the new
    command and the indices clamped.
    """
    qd = np.asarray(qdot, dtype=float)
    lo, hi = velocity_bounds(q, lower, upper, dt, margin)
    out = qd.copy()
    clamped: set[int] = set()
    xdot = J @ qd  # desired task velocity
    for _ in range(len(qd)):
        viol = [i for i in range(len(qd)) if i not in clamped and not lo[i] <= out[i] <= hi[i]]
        if not viol:
            break
        clamped.update(viol)
        S = sorted(clamped)
        F = [i for i in range(len(qd)) if i not in clamped]
        out[S] = np.clip(out[S], lo[S], hi[S])
        if not F:
            break
        JF = J[:, F]
        inv = damped_pinv(JF, damping).pinv
        residual = xdot - J[:, S] @ out[S]
        out[F] = inv @ residual + (np.eye(len(F)) - inv @ JF) @ qd[F]
    out = np.clip(out, lo, hi)  # exact bound after the last pass
    return out, tuple(sorted(clamped))
