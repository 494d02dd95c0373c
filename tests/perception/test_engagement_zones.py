"""Engagement zones (NAOqi ALEngagementZones semantics and defaults)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.errors import ConfigError
from perception.engagement import EngagementConfig, EngagementMonitor, engagement_zone


def _polar(d: float, deg: float) -> np.ndarray:
    return np.array([d * math.cos(math.radians(deg)), d * math.sin(math.radians(deg)), 0.0])


@pytest.mark.parametrize(
    ("d", "deg", "zone"),
    [
        (1.0, 0.0, 1),
        (1.49, 44.0, 1),
        (1.49, -44.0, 1),
        (1.0, 50.0, 2),  # near, on the side
        (1.0, -120.0, 2),  # near, behind
        (2.0, 0.0, 2),  # far in front
        (2.49, 30.0, 2),
        (2.0, 60.0, 3),  # far on the side
        (2.6, 0.0, 3),  # beyond SecondDistance
        (5.0, 10.0, 3),
    ],
)
def test_zone_table(d: float, deg: float, zone: int) -> None:
    assert engagement_zone(_polar(d, deg)) == zone


def test_configurable_borders() -> None:
    cfg = EngagementConfig(first_distance_m=1.0, second_distance_m=2.0, limit_angle_deg=60.0)
    assert engagement_zone(_polar(1.2, 0.0), cfg) == 2
    assert engagement_zone(_polar(0.8, 35.0), cfg) == 2
    assert engagement_zone(_polar(2.1, 0.0), cfg) == 3
    with pytest.raises(ConfigError):
        EngagementConfig(first_distance_m=3.0, second_distance_m=2.0)


def test_hysteresis_holds_the_zone_near_a_border() -> None:
    mon = EngagementMonitor(EngagementConfig(hysteresis_m=0.1))
    zero = np.zeros(3)
    zones = []
    for d in (1.40, 1.52, 1.58, 1.62, 1.55, 1.45, 1.38):
        mon.update([(7, _polar(d, 0.0), zero)])
        zones.append(mon.state(7).zone)
    assert zones == [1, 1, 1, 2, 2, 2, 1]
    assert mon.people_in_zone(1) == (7,)
    mon.update([])
    assert mon.state(7) is None and mon.people_in_zone(1) == ()


def test_approaching_and_leaving() -> None:
    mon = EngagementMonitor()
    p = _polar(2.0, 30.0)
    radial = p / np.linalg.norm(p)
    mon.update([(1, p, -0.5 * radial), (2, p, 0.5 * radial), (3, p, np.array([-0.25, 0.433, 0]))])
    assert mon.state(1).motion == "approaching"
    assert mon.state(1).radial_speed_mps == pytest.approx(-0.5)
    assert mon.state(2).motion == "leaving"
    assert mon.state(3).motion == "steady"  # tangential motion
    assert mon.state(3).radial_speed_mps == pytest.approx(0.0, abs=1e-3)
    assert mon.state(1).distance_m == pytest.approx(2.0)
    assert mon.state(1).bearing_rad == pytest.approx(math.radians(30.0))
    assert mon.people_in_zone(2) == (1, 2, 3)
