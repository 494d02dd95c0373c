"""Eye-in-hand PBVS of the base towards the box (thesis section 7.2, appendix A.2.3).

The camera rides on the (held) head, so a base twist ``v_b = B (vx, vy, wz)`` in
``base_footprint`` moves it with ``v_c = cVb v_b``. The error is the camera's pose in its
desired frame, ``cdMc = cdMo (cMo)^-1``, ``e = (cd_t_c, theta u(cdRc))``, and

.. math::

    \\dot e = L\\, {}^cV_b\\, B \\begin{bmatrix} v_x \\\\ v_y \\\\ \\omega_z\\end{bmatrix}
          = J_b u,\\qquad
    u = -\\lambda(\\|J_b^\\# e\\|_\\infty)\\, J_b^\\# e + \\lambda\\, u_1(0)\\, e^{-\\mu t}

with ``B`` the columns (v_x, v_y, w_z) of a planar twist. The base has three DOF for a
six-dimensional error: the law is the least-squares solution on the *full* 6-D error
restricted to the base's columns (as ViSP's ``vpServo`` and the thesis's own code did).
Selecting three rows instead would depend on how the camera is tilted (its optical z
mixes forward and down motion); least squares uses every component with the geometry
the model gives, converges exactly wherever ``cdMo`` is reachable by a planar motion, and
otherwise settles at the pose closest to it in the ``L``-weighted sense. The command is
scaled as a whole (its direction kept) to at most 0.55 m/s and 2 rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.frames import twist_transform
from servo.config import BaseServoConfig
from servo.errors import ServoError
from servo.gain import AdaptiveGain, continuity_term
from servo.linalg import damped_pinv
from servo.pbvs import camera_pose_error, interaction_matrix, pose_to_error

#: Columns (vx, vy, wz) of a (6,) twist (v, w).
PLANAR_COLUMNS = (0, 1, 5)


@dataclass(frozen=True)
class BaseCommand:
    """One tick of the base servo."""

    twist: np.ndarray  # (3,) (vx [m/s], vy [m/s], wz [rad/s]) in base_footprint
    error: np.ndarray  # (6,) (cd_t_c [m], theta u [rad])
    gain: float  # [1/s]
    scale: float  # saturation factor in (0, 1]
    sigma_min: float  # smallest singular value of J_b


def base_task_jacobian(cdMc: np.ndarray, cMb: np.ndarray) -> np.ndarray:
    """(6, 3) ``J_b = L(cdMc) cVb B``."""
    return interaction_matrix(cdMc) @ twist_transform(cMb)[:, PLANAR_COLUMNS]


def saturate_planar(
    u: np.ndarray, max_linear: float, max_angular: float
) -> tuple[np.ndarray, float]:
    """Scale ``(vx, vy, wz)`` as a whole to ``||(vx, vy)|| <= max_linear``, ``|wz| <= max_angular``.

    Returns the scaled twist and the factor.
    """
    lin = float(math.hypot(u[0], u[1]))
    s = 1.0
    if lin > max_linear:
        s = min(s, max_linear / lin)
    if abs(u[2]) > max_angular:
        s = min(s, max_angular / abs(u[2]))
    return s * u, s


class BaseServo:
    """``step(cMo, cMb, t) -> BaseCommand``; :meth:`reset` when the task (re)starts."""

    def __init__(self, config: BaseServoConfig | None = None) -> None:
        self.config = config or BaseServoConfig()
        self.cdMo = self.config.cdMo_matrix
        self.gain = AdaptiveGain(self.config.gain)
        if not self.gain.is_positive:
            raise ServoError(
                f"base gain {self.config.gain} is not positive for every error; the servo "
                "would diverge"
            )
        self._t0: float | None = None
        self._u1_0: np.ndarray | None = None
        self.last: BaseCommand | None = None

    def reset(self) -> None:
        """Start a new task at the next step."""
        self._t0 = None
        self._u1_0 = None
        self.last = None

    def step(self, cMo: np.ndarray, cMb: np.ndarray, t: float) -> BaseCommand:
        """Base twist for this tick from the measured ``cMo``, the model's ``cMb`` and sim time."""
        cdMc = camera_pose_error(self.cdMo, cMo)
        e = pose_to_error(cdMc)
        J = base_task_jacobian(cdMc, np.asarray(cMb, dtype=float))
        inv = damped_pinv(J, self.config.damping)
        u1 = inv.pinv @ e  # (3,)
        lam = self.gain(u1)
        if self._t0 is None or self._u1_0 is None:
            self._t0 = float(t)
            self._u1_0 = u1.copy()
        u = -lam * u1
        if self.config.continuity:
            u = u + continuity_term(lam, self._u1_0, float(t) - self._t0, self.config.mu)
        u, s = saturate_planar(u, self.config.max_linear, self.config.max_angular)
        self.last = BaseCommand(u, e, lam, s, inv.sigma_min)
        return self.last
