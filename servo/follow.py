"""Person following: a 2-feature image-based servo of the base (thesis A.5, after visp_naoqi).

visp_naoqi's ``vpPepperFollowPeople`` servoes the base on two features of the person: the
image abscissa ``x`` of the head and ``log(Z / Z*)`` (ViSP ``vpFeatureDepth``) with
``Z* = 1.2 m``. We use the same features in a virtual camera ``v`` at the base origin looking
along the base x axis (z_v = x_b, x_v = -y_b, y_v = -z_b), so they follow from the person's
position ``p_b = (px, py)`` in the base frame alone::

    x = X / Z = -py / px,        Z = px,        s = (x, log(Z / Z*)),   s* = (0, 0)

For a person moving with velocity ``(wx, wy)`` (base axes) and a base twist ``u = (vx, vy, wz)``,
``p' = v_p - v - wz e_z x p``, which gives ``s' = L u + ds/dt`` with (ViSP's point and depth
interaction matrices, restricted to the base's three degrees of freedom)::

    L = [[x / Z,  1 / Z,  1 + x^2],        ds/dt = [(py wx - px wy) / px^2,
         [-1 / Z,     0,       -x]]                  wx / px]

The law imposes ``s' = -lambda e``: ``u = -L^+ (lambda e + ds/dt)``. Without the lateral
degree of freedom (default: the robot turns towards the person, as a follower does) ``L`` is
2 x 2 with ``det = 1 / Z``, always invertible. ``ds/dt`` is the feed-forward of the person's
own motion (from the Kalman filter; zero if unknown); it removes the lag of a proportional law
behind a walking person. ``lambda`` is ViSP's adaptive gain
``lambda(|e|) = (l0 - linf) exp(-l0' |e| / (l0 - linf)) + linf`` (visp_naoqi: 1.0, 0.8, 7).

Limits: the twist is scaled uniformly into the base limits (|v| <= 0.55 m/s, |wz| <= 2 rad/s:
Pepper's base), and a person outside the virtual camera's field (``|bearing| >
max_bearing_deg``, or behind) is first turned to in place (status ``turning``).

Safety (issue #6): a person may walk at up to 1 m/s, faster than the base can reverse, so
backing off along the line of sight alone cannot keep ``d_s = safety_distance_m``. Every
command is checked against the person's predicted closest approach: with the relative
velocity ``r = v_p - v`` (person velocity ``v_p``, nominal base velocity ``v``, rotation ignored),

    t* = clip(-p.r / |r|^2, 0, T),       d_pred = |p + r t*|,

and the nominal twist is replaced by an evasion when ``d < d_s`` or (the person approaches at
more than ``evade_min_speed_mps`` and ``d_pred < d_s + evade_margin_m``). The evasion moves
at the base's full speed ``s`` partly along the person's walking direction ``v_p^`` and partly
along ``n^``, the normal from the person's line to the robot::

    v = a v_p^ + sqrt(s^2 - a^2) n^,        a = min(s^2 / |v_p|, |v_p|, s)

For ``s < |v_p|`` this is the direction that maximises the passing distance
(``d_min = d sin(asin(s / |v_p|))`` for a robot on the person's line); for ``s >= |v_p|`` the gap
along the line is held and the rest of the speed steps aside. Without a walking person
(``|v_p|`` below ``evade_min_speed_mps``) it is a straight retreat ``v = -s p^``. The side of
``n^`` is committed when an evasion starts (the sign of the robot's offset from the person's
line, the walker's left when on it) and kept until the evasion ends: a person walking straight
at the robot puts it near the line, where noise would otherwise flip the side every frame and
cancel the step aside. Both have
``v . p <= 0``: never towards the person. The base keeps turning towards the person
(``wz = turn_gain * bearing``) so the camera keeps them. With ``allow_reverse = False`` a
person nearer than ``d_s`` stops the base instead (visp_naoqi's behaviour). Status
``too_close`` (nearer than ``d_s``) or ``evading``.

A person who is not seen right now (a tracker's prediction) may have walked towards the
robot, so the prediction is never driven towards: :func:`retreat_only` keeps a twist's
translation only if it moves away from the predicted position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from core.errors import ConfigError

FOLLOW_STATUSES = ("following", "converged", "turning", "too_close", "evading", "invalid")


@dataclass(frozen=True)
class FollowConfig:
    """Follow servo settings (thesis A.5; visp_naoqi ``vpPepperFollowPeople`` defaults)."""

    desired_distance_m: float = 1.2  # Z*: visp_naoqi m_Zd
    safety_distance_m: float = 0.6  # nearer than this: stop
    gain_zero: float = 1.0  # adaptive gain lambda(0): visp_naoqi initStandard(1.0, 0.8, 7)
    gain_inf: float = 0.8  # lambda(inf)
    gain_slope: float = 7.0  # lambda'(0)
    use_lateral: bool = False  # also use vy (pseudo-inverse over (vx, vy, wz))
    allow_reverse: bool = True  # back off when nearer than Z* (visp_naoqi setReverse)
    feedforward: bool = True  # compensate the person's own velocity when it is given
    max_linear_mps: float = 0.55  # Pepper base limit [m/s]
    max_angular_rps: float = 2.0  # Pepper base limit [rad/s]
    max_bearing_deg: float = 60.0  # beyond this, turn in place first [deg]
    turn_gain: float = 1.5  # wz = turn_gain * bearing while turning [1/s]
    converged_distance_m: float = 0.05  # |d - Z*| below this ...
    converged_bearing_deg: float = 5.0  # ... and |bearing| below this: converged
    evade_horizon_s: float = 2.0  # T: look-ahead of the closest-approach check [s]
    evade_margin_m: float = 0.15  # evade when the predicted approach is within d_s + this [m]
    evade_min_speed_mps: float = 0.15  # a person approaching slower than this does not trigger

    def __post_init__(self) -> None:
        if not 0.0 < self.safety_distance_m < self.desired_distance_m:
            raise ConfigError(
                "follow: need 0 < safety_distance_m < desired_distance_m, got "
                f"{self.safety_distance_m}, {self.desired_distance_m}"
            )
        if not (self.gain_zero >= self.gain_inf > 0.0 and self.gain_slope >= 0.0):
            raise ConfigError(f"follow: need gain_zero >= gain_inf > 0, slope >= 0: {self}")
        if min(self.max_linear_mps, self.max_angular_rps, self.turn_gain) <= 0.0:
            raise ConfigError("follow: limits and turn gain must be > 0")
        if not 0.0 < self.max_bearing_deg < 90.0:
            raise ConfigError("follow: max_bearing_deg must be in (0, 90)")
        if min(self.evade_horizon_s, self.evade_min_speed_mps) <= 0.0 or self.evade_margin_m < 0:
            raise ConfigError("follow: evade horizon and speed must be > 0, margin >= 0")

    def gain(self, error_norm: float) -> float:
        """Adaptive gain ``lambda(|e|)`` (ViSP ``vpAdaptiveGain``)."""
        span = self.gain_zero - self.gain_inf
        if span <= 0.0:
            return self.gain_inf
        return span * math.exp(-self.gain_slope * error_norm / span) + self.gain_inf


@dataclass(frozen=True)
class FollowCommand:
    """One step of the follow servo (satisfies ``behaviours.contracts.ServoOutput``)."""

    base_velocity: tuple[float, float, float]  # (vx [m/s], vy [m/s], wz [rad/s]) base frame
    distance_m: float  # horizontal distance to the person [m]
    distance_error_m: float  # distance_m - desired_distance_m [m]
    bearing_rad: float  # atan2(py, px) [rad], left positive
    error: np.ndarray  # (2,) feature error (x, log(Z/Z*)); zeros unless following
    status: str  # one of FOLLOW_STATUSES
    reason: str = ""
    joint_velocities: dict[str, float] = field(default_factory=dict)  # none: base only

    @property
    def t_norm(self) -> float:
        """|distance error| [m] (ServoOutput)."""
        return abs(self.distance_error_m)

    @property
    def theta(self) -> float:
        """|bearing| [rad] (ServoOutput)."""
        return abs(self.bearing_rad)

    @property
    def converged(self) -> bool:
        """At the desired distance, facing the person."""
        return self.status == "converged"


class FollowServo:
    """Follow law ``step(p_b, v_b) -> FollowCommand``; its only state is the evasion side."""

    def __init__(self, config: FollowConfig | None = None) -> None:
        self.config = config or FollowConfig()
        self._side: float | None = None  # committed evasion side (+1: walker's left), or None

    def reset(self) -> None:
        """Forget the committed evasion side."""
        self._side = None

    def interaction_matrix(self, x: float, Z: float) -> np.ndarray:
        """(2, 3) ``L`` of ``s = (x, log(Z/Z*))`` w.r.t. the base twist (vx, vy, wz)."""
        return np.array([[x / Z, 1.0 / Z, 1.0 + x * x], [-1.0 / Z, 0.0, -x]])

    def step(self, person_b: np.ndarray, velocity_b: np.ndarray | None = None) -> FollowCommand:
        """One control step.

        ``person_b``: the person in the base frame, (2,)/(3,) [m] or a (4, 4) ``bMp``;
        ``velocity_b``: the person's own velocity (not relative to the robot) in base axes,
        (2,)/(3,) [m/s], or None.
        """
        p = np.asarray(person_b, dtype=float)
        if p.shape == (4, 4):
            p = p[:3, 3]
        p = p.ravel()
        if p.size < 2 or not np.all(np.isfinite(p[:2])):
            return self._stop(math.nan, math.nan, "invalid", f"person position {p} not finite")
        px, py = float(p[0]), float(p[1])
        v_p = np.zeros(2)  # (2,) person velocity [m/s], base axes; zero if unknown
        if velocity_b is not None:
            wv = np.asarray(velocity_b, dtype=float).ravel()
            if wv.size >= 2 and np.all(np.isfinite(wv[:2])):
                v_p = wv[:2].copy()
        nominal = self._nominal(px, py, v_p if velocity_b is not None else None)
        return self._keep_clear(np.array([px, py]), v_p, self._never_closer(px, py, nominal))

    def _never_closer(self, px: float, py: float, cmd: FollowCommand) -> FollowCommand:
        r"""Nearer than ``Z*``, no translation towards the person.

        .. math:: v \leftarrow v - \max(0, v \cdot \hat p)\,\hat p \quad
                  \text{if } \|p\| < Z^*

        The law's depth feature is ``Z = p_x``, so while it turns towards an off-axis person
        it may drive forward to hold ``Z`` (``dZ/dt = -v_x + w_z p_y``), closing the true
        distance to a person who is already too near (a blind walker beside the robot, 0.53 m,
        issue #13). Only the radial part is removed; without the lateral DOF that is
        ``v_x = 0``.
        """
        d = math.hypot(px, py)
        vx, vy, wz = cmd.base_velocity
        radial = (vx * px + vy * py) / d if d > 1e-9 else 0.0
        if d >= self.config.desired_distance_m or radial <= 0.0:
            return cmd
        if self.config.use_lateral:
            vx, vy = vx - radial * px / d, vy - radial * py / d
        else:
            vx = 0.0
        return replace(cmd, base_velocity=(vx, vy, wz))

    def _nominal(self, px: float, py: float, v_p: np.ndarray | None) -> FollowCommand:
        """The follow law without the safety check (``v_p``: person velocity or None)."""
        cfg = self.config
        d = math.hypot(px, py)
        bearing = math.atan2(py, px)
        if px <= 0.0 and abs(bearing) <= math.radians(cfg.max_bearing_deg):
            return self._stop(d, bearing, "too_close", "person at the base origin")
        if abs(bearing) > math.radians(cfg.max_bearing_deg):
            wz = float(np.clip(cfg.turn_gain * bearing, -cfg.max_angular_rps, cfg.max_angular_rps))
            return FollowCommand(
                (0.0, 0.0, wz),
                d,
                d - cfg.desired_distance_m,
                bearing,
                np.zeros(2),
                "turning",
                f"bearing {math.degrees(bearing):.0f} deg outside +-{cfg.max_bearing_deg} deg",
            )

        Z = px
        x = -py / px
        e = np.array([x, math.log(Z / cfg.desired_distance_m)])
        if not cfg.allow_reverse and e[1] < 0.0:
            e[1] = 0.0  # visp_naoqi: Z = Z* when nearer and not reversing
        dsdt = np.zeros(2)
        if cfg.feedforward and v_p is not None:
            dsdt = np.array([(py * v_p[0] - px * v_p[1]) / (px * px), v_p[0] / px])
        L = self.interaction_matrix(x, Z)
        lam = cfg.gain(float(np.linalg.norm(e)))
        rhs = -(lam * e + dsdt)
        if cfg.use_lateral:
            u = np.linalg.pinv(L) @ rhs
        else:
            uxw = np.linalg.solve(L[:, [0, 2]], rhs)
            u = np.array([uxw[0], 0.0, uxw[1]])
        if not cfg.allow_reverse:
            u[0] = max(u[0], 0.0)
        u = self._limit(u)
        err = d - cfg.desired_distance_m
        done = abs(err) < cfg.converged_distance_m and abs(bearing) < math.radians(
            cfg.converged_bearing_deg
        )
        return FollowCommand(
            (float(u[0]), float(u[1]), float(u[2])),
            d,
            err,
            bearing,
            e,
            "converged" if done else "following",
        )

    def closest_approach(self, p: np.ndarray, r: np.ndarray) -> float:
        """Predicted closest distance [m] of ``p + r t``, ``t in [0, T]`` (module docstring)."""
        rr = float(r @ r)
        t = 0.0 if rr < 1e-12 else min(max(-float(p @ r) / rr, 0.0), self.config.evade_horizon_s)
        return float(np.linalg.norm(p + r * t))

    def evasion_velocity(
        self, p: np.ndarray, v_p: np.ndarray, side: float | None = None
    ) -> np.ndarray:
        """(2,) [m/s] evasive base velocity ``a v_p^ + sqrt(s^2 - a^2) n^`` (module docstring).

        ``side``: +1 / -1 puts ``n^`` on the walker's left / right whatever the offset says;
        None takes the offset's side.
        """
        cfg = self.config
        s = cfg.max_linear_mps
        d = float(np.linalg.norm(p))
        p_hat = p / d if d > 1e-9 else np.array([1.0, 0.0])
        vp = float(np.linalg.norm(v_p))
        if vp < cfg.evade_min_speed_mps or float(v_p @ p_hat) >= 0.0:
            return -s * p_hat  # not walking at the robot: straight retreat
        vp_hat = v_p / vp
        left = np.array([-vp_hat[1], vp_hat[0]])  # the walker's left
        if side is None:
            side = self.offset_side(p, v_p)
        n_hat = math.copysign(1.0, side) * left
        a = min(s * s / vp, vp, s)
        return a * vp_hat + math.sqrt(max(s * s - a * a, 0.0)) * n_hat

    @staticmethod
    def offset_side(p: np.ndarray, v_p: np.ndarray) -> float:
        """+1 if the robot (at ``-p`` from the person) is on the walker's left, else -1.

        On the line (offset below 1 mm) the walker's left: +1.
        """
        wx, wy = float(v_p[0]), float(v_p[1])
        vp = math.hypot(wx, wy)
        if vp < 1e-9:
            return 1.0
        cross = (wx * -float(p[1]) - wy * -float(p[0])) / vp  # v_p^ x (-p): offset to the left
        return -1.0 if cross < -1e-3 else 1.0

    def _keep_clear(self, p: np.ndarray, v_p: np.ndarray, nominal: FollowCommand) -> FollowCommand:
        """Replace ``nominal`` by an evasion when the person is or will be too near."""
        cfg = self.config
        d = float(np.linalg.norm(p))
        bearing = nominal.bearing_rad
        too_close = d < cfg.safety_distance_m
        if not cfg.allow_reverse:
            if too_close:
                return self._stop(d, bearing, "too_close", f"{d:.2f} m < {cfg.safety_distance_m} m")
            return nominal
        p_hat = p / d if d > 1e-9 else np.array([1.0, 0.0])
        closing = -float(v_p @ p_hat)  # [m/s] the person's own speed towards the robot
        v_nom = np.array(nominal.base_velocity[:2])
        d_pred = self.closest_approach(p, v_p - v_nom)
        clear = cfg.safety_distance_m + cfg.evade_margin_m
        if not too_close and (closing < cfg.evade_min_speed_mps or d_pred >= clear):
            self._side = None
            return nominal
        if self._side is None:
            self._side = self.offset_side(p, v_p)
        v = self.evasion_velocity(p, v_p, self._side)
        wz = float(np.clip(cfg.turn_gain * bearing, -cfg.max_angular_rps, cfg.max_angular_rps))
        if too_close:
            status, reason = "too_close", f"{d:.2f} m < {cfg.safety_distance_m} m: backing off"
        else:
            status = "evading"
            reason = f"person approaching at {closing:.2f} m/s, predicted {d_pred:.2f} m"
        return FollowCommand(
            (float(v[0]), float(v[1]), wz),
            d,
            d - cfg.desired_distance_m,
            bearing,
            np.zeros(2),
            status,
            reason,
        )

    def _limit(self, u: np.ndarray) -> np.ndarray:
        """Scale the twist uniformly so that |(vx, vy)| and |wz| are within the base limits."""
        cfg = self.config
        scale = max(
            1.0,
            float(math.hypot(u[0], u[1])) / cfg.max_linear_mps,
            abs(float(u[2])) / cfg.max_angular_rps,
        )
        return u / scale

    def _stop(self, d: float, bearing: float, status: str, reason: str) -> FollowCommand:
        err = d - self.config.desired_distance_m
        return FollowCommand((0.0, 0.0, 0.0), d, err, bearing, np.zeros(2), status, reason)


def retreat_only(
    base_velocity: tuple[float, float, float], person_b: np.ndarray
) -> tuple[float, float, float]:
    """Keep the translation of ``(vx, vy, wz)`` only if it moves away from ``person_b``.

    ``(vx, vy) . p_b < 0`` (strictly away from the person's position ``p_b``, base frame,
    (2,)/(3,) [m]): kept as is; otherwise only the rotation ``wz`` is kept. The rule for a
    person who is not seen now: never towards them; turning to them, or away, is allowed.
    """
    vx, vy, wz = (float(v) for v in base_velocity)
    if vx * float(person_b[0]) + vy * float(person_b[1]) < 0.0:
        return (vx, vy, wz)
    return (0.0, 0.0, wz)
