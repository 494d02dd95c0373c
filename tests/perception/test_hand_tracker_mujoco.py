"""HandTracker on frames rendered from the MuJoCo world (bottom camera, two light levels)."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_roundels import in_view

from perception.camera import CameraIntrinsics
from perception.hand_tracker import HandTracker
from perception.roundel_pose import HandMarkerLayout
from servo.frames import inv, pose_error

mujoco = pytest.importorskip("mujoco")
world_mod = pytest.importorskip("sim.world")
gt_mod = pytest.importorskip("sim.ground_truth")

CAM = CameraIntrinsics()
LAYOUT = HandMarkerLayout()


def _views(n: int, seed: int):
    """(image, true cMh) pairs: random right-arm/head configurations with the plate in view."""
    world = world_mod.World(world_mod.WorldConfig(randomize=False))
    truth = gt_mod.GroundTruth(world)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(3000):
        if len(out) == n:
            break
        q = {
            "RShoulderPitch": rng.uniform(-0.2, 1.2),
            "RShoulderRoll": rng.uniform(-1.2, 0.0),
            "RElbowYaw": rng.uniform(-0.5, 2.0),
            "RElbowRoll": rng.uniform(0.2, 1.5),
            "RWristYaw": rng.uniform(-1.5, 1.5),
            "HeadPitch": rng.uniform(0.0, 0.6),
            "HeadYaw": rng.uniform(-0.6, 0.2),
        }
        for name, v in q.items():
            world.set_joint(name, v)
        mujoco.mj_forward(world.model, world.data)
        cMh = inv(truth.wM("c")) @ truth.wM("h")
        d = float(np.linalg.norm(cMh[:3, 3]))
        tilt = np.degrees(np.arccos(np.clip(-cMh[:3, 2] @ cMh[:3, 3] / d, -1, 1)))
        if not (0.25 <= d <= 0.6 and tilt <= 60.0 and in_view(cMh, CAM, LAYOUT, whole_plate=False)):
            continue
        world.set_light((0.6, 1.3)[len(out) % 2])
        out.append((world.render_now("CameraBottom"), cMh))
    world.close()
    return out


def test_rendered_hand_poses() -> None:
    """Measured: 24/24 found with the plate's 10 mm white margin (21/24 with the first 2 mm
    margin, where a ring merged with the dark hand shell); median 0.7 mm, 0.3 deg."""
    views = _views(24, seed=3)
    assert len(views) >= 12, "could not find enough arm configurations with the plate in view"
    t_err, r_err, found = [], [], 0
    for img, cMh in views:
        obs = HandTracker(CAM).update(img, CAM)
        if obs.ok:
            found += 1
            et, er = pose_error(obs.cMh, cMh)
            t_err.append(et)
            r_err.append(np.degrees(er))
    assert found / len(views) >= 0.95
    assert np.median(t_err) < 0.002  # [m]
    assert np.median(r_err) < 1.0  # [deg]
