"""Engagement zones (our stand-in for NAOqi's ALEngagementZones, thesis appendix A.5.3).

The space around the robot is split by two distances and a frontal angle (NAOqi defaults:
``FirstDistance = 1.5 m``, ``SecondDistance = 2.5 m``, ``LimitAngle = 90 deg``, the full
aperture of the frontal cone, i.e. +-45 deg about the base x axis). With ``d`` the horizontal
distance from the base origin and ``phi = atan2(y, x)`` the bearing, ``front = |phi| <= 45 deg``:

======  ========================================================================
zone 1  near, in front: ``front and d < FirstDistance``
zone 2  far in front, or near on the sides:
        ``(front and FirstDistance <= d < SecondDistance) or (not front and d < FirstDistance)``
zone 3  everything else: far on the sides, or beyond ``SecondDistance``
======  ========================================================================

:class:`EngagementMonitor` adds what NAOqi derives from the people tracker: the zone of each
tracked person with a hysteresis margin (a person on a border does not flicker between zones),
the lists of people per zone, and whether a person approaches or leaves (radial speed).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from core.errors import ConfigError


@dataclass(frozen=True)
class EngagementConfig:
    """Zone borders (NAOqi ALEngagementZones defaults, thesis A.5.3)."""

    first_distance_m: float = 1.5  # FirstDistance
    second_distance_m: float = 2.5  # SecondDistance
    limit_angle_deg: float = 90.0  # LimitAngle: full aperture of the frontal cone
    hysteresis_m: float = 0.1  # a zone change needs this much past a distance border [m]
    hysteresis_deg: float = 5.0  # ... or past the cone's border [deg]
    radial_speed_mps: float = 0.2  # |d'(t)| above this: approaching / leaving [m/s]

    def __post_init__(self) -> None:
        if not 0.0 < self.first_distance_m < self.second_distance_m:
            raise ConfigError(
                "engagement zones: need 0 < first_distance_m < second_distance_m, got "
                f"{self.first_distance_m}, {self.second_distance_m}"
            )
        if not 0.0 < self.limit_angle_deg <= 360.0:
            raise ConfigError(f"engagement zones: limit_angle_deg in (0, 360], got {self}")
        if min(self.hysteresis_m, self.hysteresis_deg) < 0.0 or self.radial_speed_mps <= 0.0:
            raise ConfigError("engagement zones: hysteresis >= 0 and radial_speed_mps > 0")


def engagement_zone(
    p_b: np.ndarray,
    config: EngagementConfig | None = None,
    distance_margin_m: float = 0.0,
    angle_margin_deg: float = 0.0,
) -> int:
    """Zone (1, 2 or 3) of a point ``p_b`` (2,)/(3,) [m] in the base frame (table above).

    The margins widen the frontal cone and move both distance borders outwards (used for
    hysteresis: a person already in a zone keeps it until past the margin).
    """
    cfg = config or EngagementConfig()
    x, y = float(p_b[0]), float(p_b[1])
    d = math.hypot(x, y)
    front = abs(math.degrees(math.atan2(y, x))) <= 0.5 * cfg.limit_angle_deg + angle_margin_deg
    near = d < cfg.first_distance_m + distance_margin_m
    far = d >= cfg.second_distance_m + distance_margin_m
    if front and near:
        return 1
    if (front and not far) or near:
        return 2
    return 3


@dataclass(frozen=True)
class EngagementState:
    """Zone and motion of one person."""

    track_id: int
    zone: int  # 1, 2 or 3
    distance_m: float  # [m] horizontal distance from the base
    bearing_rad: float  # [rad] atan2(y, x) in the base frame
    radial_speed_mps: float  # [m/s] d'(t) of the distance, > 0 leaving
    motion: str  # "approaching" | "leaving" | "steady"


class EngagementMonitor:
    """Zone of each tracked person, with hysteresis, and the lists of people per zone."""

    def __init__(self, config: EngagementConfig | None = None) -> None:
        self.config = config or EngagementConfig()
        self._zone: dict[int, int] = {}
        self._states: dict[int, EngagementState] = {}

    def reset(self) -> None:
        """Forget everybody."""
        self._zone.clear()
        self._states.clear()

    def update(self, people: Iterable[tuple[int, np.ndarray, np.ndarray]]) -> None:
        """Refresh from ``(track_id, p_b (3,) [m], v_rel_b (3,) [m/s])`` of the people seen now.

        ``v_rel_b`` is the person's velocity *relative to the robot*, in base axes (zeros if
        unknown); its component along ``p_b`` is the radial speed. People not listed are removed.
        """
        cfg = self.config
        states: dict[int, EngagementState] = {}
        for tid, p_b, v_b in people:
            p = np.asarray(p_b, dtype=float)
            v = np.asarray(v_b, dtype=float)
            d = float(math.hypot(p[0], p[1]))
            radial = float((p[0] * v[0] + p[1] * v[1]) / d) if d > 1e-9 else 0.0
            zone = self._hysteretic_zone(tid, p)
            if radial <= -cfg.radial_speed_mps:
                motion = "approaching"
            elif radial >= cfg.radial_speed_mps:
                motion = "leaving"
            else:
                motion = "steady"
            states[tid] = EngagementState(
                tid, zone, d, float(math.atan2(p[1], p[0])), radial, motion
            )
        self._states = states
        self._zone = {tid: s.zone for tid, s in states.items()}

    def state(self, track_id: int) -> EngagementState | None:
        """Newest state of one person, None if not in the last update."""
        return self._states.get(track_id)

    def people_in_zone(self, zone: int) -> tuple[int, ...]:
        """Ids in ``zone`` (NAOqi ``EngagementZones/PeopleInZone<n>``), sorted."""
        return tuple(sorted(t for t, s in self._states.items() if s.zone == zone))

    def _hysteretic_zone(self, tid: int, p: np.ndarray) -> int:
        cfg = self.config
        raw = engagement_zone(p, cfg)
        prev = self._zone.get(tid)
        if prev is None or prev == raw:
            return raw
        # Keep the previous zone while the point is inside that zone grown by the margins
        # (a lower zone number is nearer/more frontal: grow outwards) or shrunk by them.
        sign = 1.0 if raw > prev else -1.0
        held = engagement_zone(p, cfg, sign * cfg.hysteresis_m, sign * cfg.hysteresis_deg)
        return prev if held == prev else raw
