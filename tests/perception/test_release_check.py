"""The vision release check (perception/release_check.py): its verdict, on recorded evidence."""

from __future__ import annotations

import numpy as np
import pytest

from perception.errors import PerceptionError
from perception.release_check import ReleaseCheck, ReleaseEvidence, ReleaseNotConfirmed
from servo.handover import DeliveryConfig


def _evidence(gripper: list[list[float]], box: list[list[float]]) -> ReleaseEvidence:
    return ReleaseEvidence([np.array(g) for g in gripper], [np.array(o) for o in box], 10)


def _check(evidence: ReleaseEvidence) -> str:
    check = ReleaseCheck(None, None, None, DeliveryConfig())  # type: ignore[arg-type]
    check.evidence = evidence
    return check.verdict()


def test_release_verdict_from_box_and_gripper_motion() -> None:
    g = [[0.30, -0.16, 0.79], [0.30, -0.16, 0.79], [0.10, -0.16, 0.56], [0.10, -0.16, 0.56]]
    stays = [[0.60, -0.18, 0.99]] * 4
    assert _check(_evidence(g, stays)) == ""
    follows = [[p[0] + 0.3, p[1], p[2] + 0.2] for p in g]  # rigidly with the hand
    assert "box moved 30.5 cm with the hand (30.5 cm)" in _check(_evidence(g, follows))
    # a box estimate drifting 6 cm over the hand's 30.5 cm: released (< half the hand's motion)
    drifts = [[0.60, -0.18, 0.99]] * 2 + [[0.66, -0.18, 0.99]] * 2
    assert _check(_evidence(g, drifts)) == ""
    # 0.6 of the hand's motion: it followed (more than half)
    part = [list(np.array(stays[0]) + 0.6 * (np.array(p) - np.array(g[0]))) for p in g]
    assert "box moved 18.3 cm with the hand (30.5 cm)" in _check(_evidence(g, part))
    assert "seen in 3 of 10 frames" in _check(_evidence(g[:3], stays[:3]))
    assert "moved only 0.0 cm" in _check(_evidence([g[0]] * 4, stays))


def test_conclude_records_the_verdict_and_raises_a_perception_error() -> None:
    check = ReleaseCheck(None, None, None, DeliveryConfig())  # type: ignore[arg-type]
    g = [[0.30, -0.16, 0.79]] * 2 + [[0.10, -0.16, 0.56]] * 2
    check.evidence = _evidence(g, [[0.60, -0.18, 0.99]] * 4)
    check.conclude()
    assert check.evidence.verdict == "confirmed"
    check.evidence = _evidence(g[:3], g[:3])
    with pytest.raises(ReleaseNotConfirmed, match="seen in 3 of 10 frames"):
        check.conclude()
    assert issubclass(ReleaseNotConfirmed, PerceptionError)
    assert check.evidence.verdict.startswith("box seen in 3")
