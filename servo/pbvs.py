"""Pose-based visual servoing: the task error and its interaction matrix (thesis 3.1).

Hand servo (eye-to-hand, eq. 3.1-3.3): the desired hand pose is fixed to the box,
``cMhd = cMo oMhd``, and the error is read from

.. math:: {}^{hd}M_h = ({}^cM_o\\,{}^oM_{hd})^{-1}\\,{}^cM_h,\\qquad
          e = ({}^{hd}t_h,\\; \\theta u), \\quad \\theta u = \\log({}^{hd}R_h)

Base servo (eye-in-hand): ``cdMc = cdMo (cMo)^-1`` and ``e = (cd_t_c, theta u(cdRc))``.

With ``v = (v, w)`` the twist of the moving frame (h, or c) expressed in itself and the
desired frame static, ``d/dt hdMh = hdMh [v]^``, hence (Malis-Chaumette; ViSP
``vpFeatureTranslation::cdMc`` and ``vpFeatureThetaU::cdRc``)

.. math::

    \\dot e = L v,\\quad L = \\begin{bmatrix} R & 0 \\\\ 0 & L_{\\theta u}\\end{bmatrix},\\quad
    L_{\\theta u} = I_3 + \\frac{\\theta}{2}[u]_\\times
      + \\Big(1 - \\frac{\\mathrm{sinc}\\,\\theta}
                       {\\mathrm{sinc}^2\\frac{\\theta}{2}}\\Big)[u]_\\times^2

with ``R = hdRh``. The sign of the ``[u]x`` term is **plus**: ``L_thetau`` is the inverse of
the right Jacobian of SO(3) at ``theta u``. The thesis prints ``-theta/2`` (eq. 3.4), which
is the matrix for ``theta u`` of ``hRhd`` (or for a twist expressed in the desired frame);
the unit tests show the difference by finite differences. Because ``L_thetau theta u =
theta u`` and ``R^-1 = R^T``, the law ``v = -lambda L^-1 e`` has the closed form

.. math:: v = -\\lambda\\, R^T\\, {}^{hd}t_h, \\qquad w = -\\lambda\\, \\theta u

under which ``d/dt hd_t_h = -lambda hd_t_h``: the origin of the hand moves on a straight
line to the goal (thesis figure 7.17), and ``theta u`` keeps its axis.
"""

from __future__ import annotations

import numpy as np

from core.frames import inv, skew, thetau
from servo.errors import ServoError


def _pose(M: np.ndarray, name: str) -> np.ndarray:
    M = np.asarray(M, dtype=float)
    if M.shape != (4, 4):
        raise ServoError(f"{name} must be a (4, 4) pose, got shape {M.shape}")
    return M


def pose_to_error(aMb: np.ndarray) -> np.ndarray:
    """(6,) ``e = (a_t_b, theta u(aRb))`` [m, rad] of a pose error ``aMb``."""
    aMb = _pose(aMb, "pose error")
    return np.concatenate([aMb[:3, 3], thetau(aMb[:3, :3])])


def hand_pose_error(cMo: np.ndarray, oMhd: np.ndarray, cMh: np.ndarray) -> np.ndarray:
    """``hdMh = (cMo oMhd)^-1 cMh`` (eq. 3.1-3.2): the hand in its desired frame."""
    return inv(_pose(cMo, "cMo") @ _pose(oMhd, "oMhd")) @ _pose(cMh, "cMh")


def camera_pose_error(cdMo: np.ndarray, cMo: np.ndarray) -> np.ndarray:
    """``cdMc = cdMo (cMo)^-1``: the camera in its desired frame (eye-in-hand base servo)."""
    return _pose(cdMo, "cdMo") @ inv(_pose(cMo, "cMo"))


def _thetau_coefficient(theta: float) -> float:
    """``(1 - sinc(theta) / sinc^2(theta/2)) / theta^2``, smooth at 0 (limit 1/12)."""
    if theta < 1e-4:
        return 1.0 / 12.0 + theta * theta / 720.0
    ratio = np.sinc(theta / np.pi) / np.sinc(theta / (2.0 * np.pi)) ** 2
    return float((1.0 - ratio) / (theta * theta))


def l_thetau(tu: np.ndarray) -> np.ndarray:
    """(3, 3) ``L_thetau`` of eq. 3.4 (sign checked, see module docstring).

    .. math:: L_{\\theta u} = I + \\tfrac12[\\theta u]_\\times
              + \\frac{1 - \\mathrm{sinc}\\,\\theta/\\mathrm{sinc}^2(\\theta/2)}{\\theta^2}
                [\\theta u]_\\times^2
    """
    tu = np.asarray(tu, dtype=float).reshape(3)
    theta = float(np.linalg.norm(tu))
    S = skew(tu)
    return np.eye(3) + 0.5 * S + _thetau_coefficient(theta) * (S @ S)


def interaction_matrix(aMb: np.ndarray) -> np.ndarray:
    """(6, 6) ``L = [[aRb, 0], [0, L_thetau]]``, ``e_dot = L v_b`` (``v_b``: twist of b in b)."""
    aMb = _pose(aMb, "pose error")
    L = np.zeros((6, 6))
    L[:3, :3] = aMb[:3, :3]
    L[3:, 3:] = l_thetau(thetau(aMb[:3, :3]))
    return L


def pbvs_twist(aMb: np.ndarray, gain: float) -> np.ndarray:
    """(6,) ``v = -lambda L^-1 e`` [m/s, rad/s]: the Cartesian PBVS law (eq. 2.4), solved."""
    e = pose_to_error(aMb)
    return -gain * np.linalg.solve(interaction_matrix(aMb), e)


def pbvs_twist_closed_form(aMb: np.ndarray, gain: float) -> np.ndarray:
    """(6,) the closed-form twin of :func:`pbvs_twist`: ``(-lambda R^T t, -lambda theta u)``."""
    aMb = _pose(aMb, "pose error")
    R, t = aMb[:3, :3], aMb[:3, 3]
    return np.concatenate([-gain * (R.T @ t), -gain * thetau(R)])
