"""People tracking over time (our stand-in for ALPeoplePerception's population, thesis A.5.2).

Each person is a constant-velocity Kalman filter on the ground plane of a *fixed* frame
``odom`` (the odometry frame of the base): tracking in the base frame would turn the robot's
own rotation into fictitious person motion. Detections arrive in the base frame and are moved
with ``odomMb`` (the base pose from :meth:`RobotInterface.base_odometry`); with a static robot
``odomMb`` may be omitted (identity).

State ``s = (x, y, vx, vy)`` [m, m/s]; over ``dt`` [s]::

    s' = F s,   F = [[I, dt I], [0, I]]
    Q  = sigma_a^2 [[dt^4/4 I, dt^3/2 I], [dt^3/2 I, dt^2 I]]   (white acceleration)
    z  = H s + r,   H = [I 0],   R = sigma_z^2 I

Association is greedy nearest neighbour on the Mahalanobis distance
``d^2 = (z - H s)^T S^-1 (z - H s)``, ``S = H P H^T + R``, gated by ``gate_chi2`` and
``gate_max_m``. The gate's ``S`` adds the manoeuvre noise below and the position a walker
can gain by changing velocity by up to ``gate_speed_change_mps`` since the last update,
``(dv dt)^2 I``, so a person who turns back is still associated with their own track.

Manoeuvres (Bar-Shalom, Li and Kirubarajan, *Estimation with Applications to Tracking and
Navigation*, 11.2 "adjustable level process noise"): a walking person mostly keeps their
velocity (``sigma_a`` small: a smooth, low-noise velocity), but stops and turns back within
a fraction of a second, which a filter tuned for the former follows with a lag of seconds.
The detector is the normalised innovation squared over a sliding window of two frames: the
innovations of a consistent filter are white, so both

    eps_1 = y_k^T S_k^-1 y_k                                          (chi^2, 2 dof)
    eps_2 = (y_k + y_k-1)^T (S_k + S_k-1)^-1 (y_k + y_k-1)             (chi^2, 2 dof)

stay below ``maneuver_chi2`` but for about two frames in a thousand; a manoeuvre makes
consecutive innovations point the same way, so ``eps_2`` grows with the square of the window
while noise does not. On detection that step is re-predicted with the manoeuvre noise
``sigma_m >= sigma_a`` (``P += Q(sigma_m^2 - sigma_a^2, dt)``, the same as predicting with
``Q(sigma_m^2, dt)`` since ``F s`` does not depend on ``Q``) before the correction, the
track is flagged ``maneuvering`` and the window restarts.

Latency: a detection describes the person at the frame's capture time (the depth camera
delivers 100 ms late in our world). :meth:`PersonTrack.at` extrapolates a snapshot to the
control time with the filter's constant-velocity model, so the follower servoes on where the
person is now, not where they were.

As in ALPeoplePerception the population is split into a *visible* list
(seen in the newest frame) and a *not visible* list (missed, but within the grace period);
a person not seen for longer than ``grace_period_s`` is dropped with a reason. A new track
is *tentative* until it has been seen ``confirm_hits`` times; a tentative track that is missed
is dropped at once (a one-frame blob is noise, not a person).

:class:`PersonStillDetector` supports the delivery: the person counts as still once the
filter's speed stays below a threshold for a hold time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from core.errors import ConfigError
from perception.people import PeoplePerceptionError, PersonDetection


@dataclass(frozen=True)
class PeopleTrackerConfig:
    """Kalman filter and population bookkeeping (thesis A.5.2 for the behaviour)."""

    grace_period_s: float = 3.0  # time before a not-visible person is dropped [s]
    accel_std: float = 0.8  # sigma_a: white acceleration of a walking person [m/s^2]
    meas_std_m: float = 0.02  # sigma_z [m]: sim detections, std 1-2.5 cm about the mean
    init_speed_std: float = 1.0  # initial velocity uncertainty of a new track [m/s]
    gate_chi2: float = 13.8  # chi^2 with 2 dof at 99.9 %
    gate_max_m: float = 1.5  # never associate farther than this [m]
    gate_speed_change_mps: float = 2.0  # dv of the gate: a 1 m/s walker turning back [m/s]
    maneuver_chi2: float = 13.8  # eps_1 or eps_2 above this (chi^2, 2 dof, 99.9 %): manoeuvre
    maneuver_accel_std: float = 4.0  # sigma_m: a person stopping or turning back [m/s^2]
    confirm_hits: int = 2  # detections before a tentative track joins the visible list

    def __post_init__(self) -> None:
        values = (self.grace_period_s, self.accel_std, self.meas_std_m, self.init_speed_std)
        if min(values) <= 0.0 or self.gate_chi2 <= 0.0 or self.gate_max_m <= 0.0:
            raise ConfigError(f"people tracker: every noise, gate and period must be > 0: {self}")
        if not self.gate_speed_change_mps >= 0.0:
            raise ConfigError(f"people tracker: gate_speed_change_mps must be >= 0: {self}")
        if self.confirm_hits < 1:
            raise ConfigError("people tracker: confirm_hits must be >= 1")
        if not (self.maneuver_chi2 > 0.0 and self.maneuver_accel_std >= self.accel_std):
            raise ConfigError(
                "people tracker: need maneuver_chi2 > 0 and maneuver_accel_std >= accel_std"
            )


@dataclass(frozen=True)
class PersonTrack:
    """Snapshot of one tracked person (frame ``odom``, see the module docstring)."""

    track_id: int
    position_odom: np.ndarray  # (2,) [m]
    velocity_odom: np.ndarray  # (2,) [m/s]
    covariance: np.ndarray  # (4, 4) of (x, y, vx, vy)
    visible: bool  # seen in the newest frame
    confirmed: bool  # seen at least ``confirm_hits`` times
    first_seen: float  # [s]
    last_seen: float  # [s]
    hits: int
    stamp: float  # [s] time the state describes (the newest frame's capture time)
    maneuvering: bool = False  # the newest correction used the manoeuvre noise

    @property
    def speed(self) -> float:
        """Estimated walking speed [m/s]."""
        return float(np.hypot(*self.velocity_odom))

    def at(self, t: float) -> PersonTrack:
        """This snapshot extrapolated to time ``t`` [s] with the constant-velocity model:
        ``p(t) = p + v (t - stamp)``, ``P(t) = F P F^T`` (no process noise added: the
        extrapolation is a prediction for control over a frame's latency, not a filter step).
        ``t`` before ``stamp`` or not finite: the snapshot itself."""
        dt = float(t) - self.stamp
        if not (math.isfinite(dt) and dt > 0.0):
            return self
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        return replace(
            self,
            position_odom=self.position_odom + self.velocity_odom * dt,
            covariance=F @ self.covariance @ F.T,
            stamp=float(t),
        )

    def position_in_base(self, odomMb: np.ndarray | None = None) -> np.ndarray:
        """(3,) [m] body centre on the floor in the base frame: ``bModom @ p_odom``."""
        p = np.array([self.position_odom[0], self.position_odom[1], 0.0])
        if odomMb is None:
            return p
        R, t = odomMb[:3, :3], odomMb[:3, 3]
        q = R.T @ (p - t)
        return np.array([q[0], q[1], 0.0])

    def velocity_in_base(self, odomMb: np.ndarray | None = None) -> np.ndarray:
        """(3,) [m/s] the person's own velocity (not relative to the robot), base axes."""
        v = np.array([self.velocity_odom[0], self.velocity_odom[1], 0.0])
        return v if odomMb is None else odomMb[:3, :3].T @ v


@dataclass(frozen=True)
class DroppedTrack:
    """A person removed from the population, and why."""

    track_id: int
    last_seen: float  # [s]
    reason: str


@dataclass(frozen=True)
class TrackerUpdate:
    """Population after one frame (confirmed people only in the two lists)."""

    stamp: float
    visible: tuple[PersonTrack, ...]
    not_visible: tuple[PersonTrack, ...]
    arrived: tuple[int, ...]  # ids confirmed in this frame ("JustArrived")
    dropped: tuple[DroppedTrack, ...]  # removed in this frame


@dataclass
class _Track:
    track_id: int
    s: np.ndarray  # (4,)
    P: np.ndarray  # (4, 4)
    first_seen: float
    last_seen: float
    hits: int = 1
    visible: bool = True
    confirmed: bool = False
    maneuvering: bool = False
    dt: float = 0.0  # [s] of the newest prediction
    window: tuple[np.ndarray, np.ndarray] | None = None  # previous (y, S) of the eps_2 window


class PeopleTracker:
    """Multi-person constant-velocity Kalman tracker with visible / not-visible lists."""

    def __init__(self, config: PeopleTrackerConfig | None = None) -> None:
        self.config = config or PeopleTrackerConfig()
        self._tracks: dict[int, _Track] = {}
        self._dropped: dict[int, DroppedTrack] = {}  # confirmed people dropped, by id
        self._next_id = 1
        self._stamp: float | None = None

    def reset(self) -> None:
        """Forget everybody (ids keep increasing)."""
        self._tracks.clear()
        self._dropped.clear()
        self._stamp = None

    @property
    def stamp(self) -> float | None:
        """Time of the newest update [s], None before the first."""
        return self._stamp

    def update(
        self,
        detections: Sequence[PersonDetection | np.ndarray],
        stamp: float,
        odomMb: np.ndarray | None = None,
    ) -> TrackerUpdate:
        """Predict every track to ``stamp`` [s], associate ``detections`` (base frame), update.

        ``detections`` are :class:`PersonDetection` or (2,)/(3,) base-frame positions; an empty
        sequence is a frame without a person (tracks coast and age).
        """
        cfg = self.config
        if not math.isfinite(stamp):
            raise PeoplePerceptionError(f"tracker stamp must be finite, got {stamp}")
        if self._stamp is not None and stamp < self._stamp:
            raise PeoplePerceptionError(f"tracker time went back: {stamp} < {self._stamp}")
        dt = 0.0 if self._stamp is None else stamp - self._stamp
        self._stamp = stamp
        z_odom = [self._to_odom(d, odomMb) for d in detections]
        z_odom = [z for z in z_odom if np.all(np.isfinite(z))]

        for tr in self._tracks.values():
            self._predict(tr, dt)

        pairs = self._associate(z_odom)
        used = set()
        arrived: list[int] = []
        for tid, j in pairs:
            tr = self._tracks[tid]
            self._correct(tr, z_odom[j])
            tr.last_seen = stamp
            tr.hits += 1
            tr.visible = True
            if not tr.confirmed and tr.hits >= cfg.confirm_hits:
                tr.confirmed = True
                arrived.append(tid)
            used.add(j)
        matched = {tid for tid, _ in pairs}

        dropped: list[DroppedTrack] = []
        for tid in list(self._tracks):
            if tid in matched:
                continue
            tr = self._tracks[tid]
            if tr.last_seen == stamp:  # created at this very stamp (a repeated frame)
                continue
            tr.visible = False
            tr.window = None  # the eps_2 window needs consecutive frames
            unseen = stamp - tr.last_seen
            if not tr.confirmed:
                reason = "tentative track not confirmed"
            elif unseen > cfg.grace_period_s:
                reason = f"not seen for {unseen:.2f} s > grace period {cfg.grace_period_s:.2f} s"
            else:
                continue
            dropped.append(DroppedTrack(tid, tr.last_seen, reason))
            if tr.confirmed:
                self._dropped[tid] = dropped[-1]
            del self._tracks[tid]

        for j, z in enumerate(z_odom):
            if j in used:
                continue
            tr = self._new_track(z, stamp)
            if tr.confirmed:
                arrived.append(tr.track_id)

        return TrackerUpdate(
            stamp=stamp,
            visible=self.visible,
            not_visible=self.not_visible,
            arrived=tuple(arrived),
            dropped=tuple(dropped),
        )

    @property
    def visible(self) -> tuple[PersonTrack, ...]:
        """Confirmed people seen in the newest frame, by id."""
        return tuple(self._snap(t) for t in self._sorted() if t.confirmed and t.visible)

    @property
    def not_visible(self) -> tuple[PersonTrack, ...]:
        """Confirmed people missed in the newest frame but still within the grace period."""
        return tuple(self._snap(t) for t in self._sorted() if t.confirmed and not t.visible)

    def track(self, track_id: int) -> PersonTrack | None:
        """The person with this id, visible or not, or None once dropped (or never existed)."""
        tr = self._tracks.get(track_id)
        return None if tr is None or not tr.confirmed else self._snap(tr)

    def dropped_track(self, track_id: int) -> DroppedTrack | None:
        """Why a confirmed person was removed (None while tracked, or if never confirmed)."""
        return self._dropped.get(track_id)

    def select_target(
        self, prefer_id: int | None = None, odomMb: np.ndarray | None = None
    ) -> PersonTrack | None:
        """The person to follow: ``prefer_id`` while it is tracked (visible or not), otherwise
        the nearest visible person to the base (None if nobody is visible)."""
        if prefer_id is not None:
            kept = self.track(prefer_id)
            if kept is not None:
                return kept
        people = self.visible
        if not people:
            return None
        return min(people, key=lambda t: float(np.hypot(*t.position_in_base(odomMb)[:2])))

    # -- internals ---------------------------------------------------------------------------

    @staticmethod
    def _to_odom(d: PersonDetection | np.ndarray, odomMb: np.ndarray | None) -> np.ndarray:
        p = np.asarray(getattr(d, "position_b", d), dtype=float).ravel()
        p3 = np.array([p[0], p[1], 0.0])
        if odomMb is not None:
            p3 = odomMb[:3, :3] @ p3 + odomMb[:3, 3]
        return p3[:2]

    def _sorted(self) -> list[_Track]:
        return [self._tracks[k] for k in sorted(self._tracks)]

    def _snap(self, t: _Track) -> PersonTrack:
        return PersonTrack(
            track_id=t.track_id,
            position_odom=t.s[:2].copy(),
            velocity_odom=t.s[2:].copy(),
            covariance=t.P.copy(),
            visible=t.visible,
            confirmed=t.confirmed,
            first_seen=t.first_seen,
            last_seen=t.last_seen,
            hits=t.hits,
            stamp=self._stamp if self._stamp is not None else t.last_seen,
            maneuvering=t.maneuvering,
        )

    def _new_track(self, z: np.ndarray, stamp: float) -> _Track:
        cfg = self.config
        P = np.diag([cfg.meas_std_m**2] * 2 + [cfg.init_speed_std**2] * 2)
        tr = _Track(self._next_id, np.array([z[0], z[1], 0.0, 0.0]), P, stamp, stamp)
        tr.confirmed = cfg.confirm_hits <= 1
        self._tracks[tr.track_id] = tr
        self._next_id += 1
        return tr

    @staticmethod
    def white_acceleration_noise(q: float, dt: float) -> np.ndarray:
        """(4, 4) ``Q`` of the module docstring for acceleration variance ``q`` [m^2/s^4]."""
        Q = np.zeros((4, 4))
        Q[:2, :2] = np.eye(2) * q * dt**4 / 4.0
        Q[:2, 2:] = Q[2:, :2] = np.eye(2) * q * dt**3 / 2.0
        Q[2:, 2:] = np.eye(2) * q * dt**2
        return Q

    def _predict(self, tr: _Track, dt: float) -> None:
        tr.dt = max(dt, 0.0)
        if dt <= 0.0:
            return
        cfg = self.config
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        tr.s = F @ tr.s
        tr.P = F @ tr.P @ F.T + self.white_acceleration_noise(cfg.accel_std**2, dt)

    def _maneuver_noise(self, tr: _Track) -> np.ndarray:
        """``Q(sigma_m^2 - sigma_a^2, dt)`` of the newest prediction (module docstring)."""
        cfg = self.config
        return self.white_acceleration_noise(cfg.maneuver_accel_std**2 - cfg.accel_std**2, tr.dt)

    def _innovation(
        self, tr: _Track, z: np.ndarray, maneuver: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """``y = z - H s`` and ``S = H P H^T + R`` (with the manoeuvre noise if asked)."""
        P = tr.P + self._maneuver_noise(tr) if maneuver else tr.P
        S = P[:2, :2] + np.eye(2) * self.config.meas_std_m**2
        return z - tr.s[:2], S

    def _correct(self, tr: _Track, z: np.ndarray) -> None:
        y, S = self._innovation(tr, z)
        eps = float(y @ np.linalg.solve(S, y))
        if tr.window is not None:
            y2, S2 = y + tr.window[0], S + tr.window[1]
            eps = max(eps, float(y2 @ np.linalg.solve(S2, y2)))
        tr.maneuvering = eps > self.config.maneuver_chi2
        tr.window = None if tr.maneuvering else (y, S)
        if tr.maneuvering:
            tr.P = tr.P + self._maneuver_noise(tr)
            y, S = self._innovation(tr, z)
        K = tr.P[:, :2] @ np.linalg.inv(S)  # (4, 2) Kalman gain P H^T S^-1
        tr.s = tr.s + K @ y
        IKH = np.eye(4)
        IKH[:, :2] -= K
        R = np.eye(2) * self.config.meas_std_m**2
        tr.P = IKH @ tr.P @ IKH.T + K @ R @ K.T  # Joseph form, stays symmetric PSD

    def _associate(self, z_odom: list[np.ndarray]) -> list[tuple[int, int]]:
        cfg = self.config
        costs = []
        for tid, tr in self._tracks.items():
            for j, z in enumerate(z_odom):
                y, S = self._innovation(tr, z, maneuver=True)
                S = S + np.eye(2) * (cfg.gate_speed_change_mps * tr.dt) ** 2
                d2 = float(y @ np.linalg.solve(S, y))
                if d2 <= cfg.gate_chi2 and float(np.hypot(*y)) <= cfg.gate_max_m:
                    # confirmed tracks first, then the nearest in the Mahalanobis sense
                    costs.append((not tr.confirmed, d2, tid, j))
        costs.sort()
        pairs, used_t, used_z = [], set(), set()
        for _, _, tid, j in costs:
            if tid in used_t or j in used_z:
                continue
            pairs.append((tid, j))
            used_t.add(tid)
            used_z.add(j)
        return pairs


@dataclass(frozen=True)
class PersonStillConfig:
    """When is the person standing still (to hand over the box)."""

    speed_threshold_mps: float = 0.2  # Kalman speed below this counts as still [m/s]
    hold_time_s: float = 1.0  # ... for at least this long [s]

    def __post_init__(self) -> None:
        if self.speed_threshold_mps <= 0.0 or self.hold_time_s < 0.0:
            raise ConfigError(f"person-still detector: bad thresholds {self}")


class PersonStillDetector:
    """``still`` once ``speed < speed_threshold_mps`` has held continuously for ``hold_time_s``.

    A speed above the threshold, a non-finite speed or time going backwards restarts the wait.
    """

    def __init__(self, config: PersonStillConfig | None = None) -> None:
        self.config = config or PersonStillConfig()
        self._since: float | None = None
        self._last: float | None = None

    def reset(self) -> None:
        """Forget the running wait."""
        self._since = None
        self._last = None

    @property
    def still_since(self) -> float | None:
        """Start of the current slow period [s], None while moving."""
        return self._since

    def update(self, speed: float, stamp: float) -> bool:
        """Feed one speed [m/s] at ``stamp`` [s]; True when the person is still."""
        if self._last is not None and stamp < self._last:
            self._since = None
        self._last = stamp
        if not math.isfinite(speed) or speed >= self.config.speed_threshold_mps:
            self._since = None
            return False
        if self._since is None:
            self._since = stamp
        return stamp - self._since >= self.config.hold_time_s
