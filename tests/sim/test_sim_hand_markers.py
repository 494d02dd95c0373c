"""The four hand roundels are never hidden by the robot's own geometry when the plate faces
the bottom camera (issue #2: the wrist capsule used to rise above the plate and cover m0)."""

import math

import mujoco
import numpy as np

from perception.roundel_pose import HandMarkerLayout
from servo.motion_config import DEFAULT_HEAD_POSTURE
from sim.world import INTRINSICS, World, WorldConfig

RIGHT_ARM = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll", "RWristYaw")
ROBOT_GROUPS = np.array([0, 0, 1, 0, 0, 0], dtype=np.uint8)  # the robot geoms its cameras draw
FACING_DEG = 70.0  # plate normal within this angle of the direction to the camera
RING_SAMPLES = 12  # points on each roundel's outer black ring


def marker_occlusion(world: World, layout: HandMarkerLayout) -> np.ndarray | None:
    """Per roundel, the share of its ring points hidden from CameraBottom, or None when the
    plate is not in view (centre 15 px inside the image) or not facing the camera.

    A point is hidden when the first robot surface (geom group 2) along the ray from the camera
    centre to it lies more than 0.5 mm in front of it.
    """
    m, d = world.model, world.data
    cam = d.site("CameraBottom_optical")
    wMc_R, wMc_t = cam.xmat.reshape(3, 3), cam.xpos.copy()
    h = d.site("r_hand_markers")
    R, t = h.xmat.reshape(3, 3), h.xpos.copy()
    to_cam = wMc_t - t
    if R[:, 2] @ to_cam < math.cos(math.radians(FACING_DEG)) * np.linalg.norm(to_cam):
        return None
    K = INTRINSICS["CameraBottom"]
    for p in (t, *(t + R[:, :2] @ np.array(c) for c in layout.centres)):
        X, Y, Z = wMc_R.T @ (p - wMc_t)
        if Z <= 0.05:
            return None
        u, v = K.u0 + K.px * X / Z, K.v0 + K.py * Y / Z
        if not (15 <= u < K.width - 15 and 15 <= v < K.height - 15):
            return None
    r = 0.5 * layout.outer_diameter - 0.001  # [m] on the black ring, 1 mm inside its edge
    angles = np.linspace(0.0, 2.0 * math.pi, RING_SAMPLES, endpoint=False)
    geomid = np.zeros(1, dtype=np.int32)
    out = np.zeros(len(layout.centres))
    for i, (cx, cy) in enumerate(layout.centres):
        hidden = 0
        for a in angles:
            p = t + R @ np.array([cx + r * math.cos(a), cy + r * math.sin(a), 0.0])
            vec = p - wMc_t
            dist = np.linalg.norm(vec)
            hit = mujoco.mj_ray(m, d, wMc_t, vec / dist, ROBOT_GROUPS, True, -1, geomid)
            hidden += bool(0.0 <= hit < dist - 5e-4)
        out[i] = hidden / RING_SAMPLES
    return out


def sample_in_view(n_wanted: int, seed: int, max_draws: int = 20000) -> list[np.ndarray]:
    """Occlusion of the roundels over random right-arm configurations in view."""
    world = World(WorldConfig(seed=0, person="absent", initial_joints=dict(DEFAULT_HEAD_POSTURE)))
    layout = HandMarkerLayout()
    m, d = world.model, world.data
    rng = np.random.default_rng(seed)
    adr = [m.jnt_qposadr[m.joint(j).id] for j in RIGHT_ARM]
    lo = np.array([m.joint(j).range[0] for j in RIGHT_ARM])
    hi = np.array([m.joint(j).range[1] for j in RIGHT_ARM])
    out = []
    try:
        for _ in range(max_draws):
            d.qpos[adr] = rng.uniform(lo, hi)
            mujoco.mj_kinematics(m, d)
            occ = marker_occlusion(world, layout)
            if occ is not None:
                out.append(occ)
                if len(out) == n_wanted:
                    break
    finally:
        world.close()
    return out


def test_roundels_never_hidden_by_the_robot_when_the_plate_faces_the_camera():
    occ = sample_in_view(150, seed=11)
    assert len(occ) == 150  # enough in-view configurations drawn
    hidden = np.array(occ)
    np.testing.assert_array_equal(hidden, 0.0)
