"""``pepper-task bench box-tracker``: the box tracker on MuJoCo-rendered sequences.

A self-contained scene (the textured box on a medium-grey table, a camera with the thesis
intrinsics, a scalable light, a hand-like occluder) is rendered along a camera path like a
base servo's: approach from ~0.9 m to 0.45 m, hold with small motions, a hand entering and
covering part of the box, the light doubling. The tracker sees only the images; the errors
are measured against the known pose here (benchmarks may read the simulator).

Initialisation is measured on seeded random placements (box 0.35-1.0 m, in view): success when
the mean reprojection error of the 8 box corners is under 2 px and the rotation error under
10 deg (a pixel criterion: at 1 m one pixel is 3.7 mm laterally and several mm in depth).

Camera rendering: ``focal``/``sensorsize`` give (px, py) and ``principalpixel`` =
(W/2 - 0.5 - u0, H/2 - 0.5 - v0) puts the principal point at (u0, v0) with pixel centres at
integer coordinates (checked to 0.25 px in tests/perception/test_box_texture.py). The camera
is a mocap body; ``wMc`` is the optical frame, MuJoCo's camera frame is ``wMc diag(1,-1,-1)``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pepper_task.errors import ConfigError
from perception.box_model import DEFAULT_MODEL, BoxModel
from perception.camera import CameraIntrinsics
from servo.frames import make_pose, pose_error

HELP = "box tracker: init success, speed and pose error on rendered sequences"
FLIP = np.diag([1.0, -1.0, -1.0])
TABLE_TOP = 0.72  # [m] height of the table surface


def scene_xml(K: CameraIntrinsics, texture: str) -> str:
    """MJCF of the test scene (the box snippet is what the main scene should use)."""
    return f"""
<mujoco model="box_test">
  <visual>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <global offwidth="{K.width}" offheight="{K.height}"/>
  </visual>
  <asset>
    <texture name="box_tex" type="cube" gridsize="3 4" gridlayout=".U..LFRB.D.."
             file="{texture}"/>
    <material name="box_mat" texture="box_tex" specular="0.1" shininess="0.1"/>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.35 0.3 0.25"
             rgb2="0.25 0.22 0.2" width="64" height="64"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0.4 -0.6 2.2" dir="-0.2 0.3 -1" directional="true"
           diffuse="0.55 0.55 0.55" specular="0 0 0"/>
    <geom name="floor" type="plane" size="4 4 0.1" material="floor_mat"/>
    <geom name="wall" type="box" pos="2.2 0 1" size="0.05 4 1" rgba="0.75 0.75 0.72 1"/>
    <geom name="table" type="box" pos="0 0 {TABLE_TOP - 0.02}" size="0.6 0.5 0.02"
          rgba="0.5 0.5 0.5 1"/>
    <body name="box" mocap="true" pos="0 0 {TABLE_TOP + 0.05}">
      <geom name="box" type="box" size="0.0225 0.0225 0.05" material="box_mat"/>
    </body>
    <body name="occluder" mocap="true" pos="0 0 -5">
      <geom type="box" size="0.04 0.012 0.045" rgba="0.85 0.65 0.55 1"/>
      <geom type="capsule" fromto="0.03 0 0.045 0.03 0 0.09" size="0.009"
            rgba="0.85 0.65 0.55 1"/>
      <geom type="capsule" fromto="0.0 0 0.045 0.0 0 0.1" size="0.009" rgba="0.85 0.65 0.55 1"/>
      <geom type="capsule" fromto="-0.03 0 0.045 -0.03 0 0.095" size="0.009"
            rgba="0.85 0.65 0.55 1"/>
    </body>
    <body name="cam" mocap="true" pos="0 0 1.5">
      <camera name="cam" resolution="{K.width} {K.height}"
              sensorsize="{K.width / K.px:.9f} {K.height / K.py:.9f}" focal="1 1"
              principalpixel="{K.width / 2 - 0.5 - K.u0:.7f} {K.height / 2 - 0.5 - K.v0:.7f}"/>
    </body>
  </worldbody>
</mujoco>"""


def look_at(eye: np.ndarray, target: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """``wMc`` of an optical frame at ``eye`` looking at ``target``, x level, rolled [rad]."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], 1)
    c, s = np.cos(roll), np.sin(roll)
    R = R @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return make_pose(R, eye)


def _quat(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(9))
    return q


class BoxScene:
    """Render the box on the table from arbitrary camera poses."""

    def __init__(self, K: CameraIntrinsics | None = None) -> None:
        from pepper_task.gl import configure_headless_gl

        configure_headless_gl()
        import mujoco

        self._mj = mujoco
        self.K = K or CameraIntrinsics()
        self.box_model = BoxModel.load(DEFAULT_MODEL)
        self.model = mujoco.MjModel.from_xml_string(
            scene_xml(self.K, str(self.box_model.texture_path))
        )
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, self.K.height, self.K.width)
        self._light0 = self.model.light_diffuse.copy()
        self._amb0 = self.model.vis.headlight.ambient.copy()
        self._dif0 = self.model.vis.headlight.diffuse.copy()
        self._mocap = {n: self.model.body(n).mocapid[0] for n in ("box", "occluder", "cam")}
        self.set_box(0.0, 0.0, 0.0)

    def set_box(self, x: float, y: float, yaw: float) -> None:
        """Box standing on the table at (x, y) [m] with yaw [rad]."""
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        self.wMo = make_pose(R, [x, y, TABLE_TOP + 0.05])
        i = self._mocap["box"]
        self.data.mocap_pos[i] = self.wMo[:3, 3]
        self.data.mocap_quat[i] = _quat(R)

    def set_light(self, scale: float) -> None:
        """Scale every light (sun and headlight) by ``scale``."""
        self.model.light_diffuse[:] = self._light0 * scale
        self.model.vis.headlight.ambient[:] = self._amb0 * scale
        self.model.vis.headlight.diffuse[:] = self._dif0 * scale

    def set_occluder(self, wMh: np.ndarray | None) -> None:
        """Place the hand-like occluder (None: out of the way)."""
        i = self._mocap["occluder"]
        if wMh is None:
            self.data.mocap_pos[i] = [0, 0, -5]
            self.data.mocap_quat[i] = [1, 0, 0, 0]
        else:
            self.data.mocap_pos[i] = wMh[:3, 3]
            self.data.mocap_quat[i] = _quat(wMh[:3, :3])

    def render(self, wMc: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 RGB image seen from optical frame ``wMc``."""
        i = self._mocap["cam"]
        self.data.mocap_pos[i] = wMc[:3, 3]
        self.data.mocap_quat[i] = _quat(wMc[:3, :3] @ FLIP)
        self._mj.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera="cam")
        return self.renderer.render().copy()

    def cMo(self, wMc: np.ndarray) -> np.ndarray:
        """Pose of the box in the camera (what the tracker should report)."""
        return np.linalg.inv(wMc) @ self.wMo

    def close(self) -> None:
        self.renderer.close()


def orbit_pose(
    scene: BoxScene,
    distance: float,
    azimuth: float,
    elevation: float,
    roll: float = 0.0,
    aim: np.ndarray | None = None,
) -> np.ndarray:
    """Camera ``wMc`` at ``distance`` [m] from the box centre, azimuth/elevation [rad] in the
    world, looking at the box centre shifted by ``aim`` (3,) [m] in the world."""
    c = scene.wMo[:3, 3]
    eye = c + distance * np.array(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
    )
    target = c if aim is None else c + np.asarray(aim)
    return look_at(eye, target, roll)


@dataclass(frozen=True)
class SeqFrame:
    """One frame of a rendered test sequence."""

    wMc: np.ndarray  # (4, 4) camera optical frame in the world
    light: float  # light scale (1 nominal)
    wMh: np.ndarray | None  # occluder pose or None
    phase: str  # "approach" | "hold" | "occlusion" | "light_change"
    stamp: float  # [s]


def sequence(scene: BoxScene, n_frames: int, seed: int, fps: float = 15.0) -> list[SeqFrame]:
    """A base-servo-like camera path around the box, in four phases of ``n_frames / 4``:

    approach (0.9 m -> 0.45 m, smooth), hold at 0.45 m (slow sway of a few mm and a degree),
    a hand sliding in front of the box covering up to ~40% of it and leaving, the light
    ramping to twice its intensity within 5 frames. Seeded azimuth and sway phases."""
    if n_frames < 8:
        raise ConfigError("box-tracker bench: need at least 8 frames")
    rng = np.random.default_rng(seed)
    # seen across a vertical edge of the box (two side faces in view), +-0.5 rad: a single
    # face seen head-on leaves the yaw weakly observable (known limitation, see the report)
    yaw = float(np.arctan2(scene.wMo[1, 0], scene.wMo[0, 0]))
    az0 = yaw + np.pi / 4 + 0.5 * np.pi * int(rng.integers(4)) + rng.uniform(-0.5, 0.5)
    ph = rng.uniform(0, 2 * np.pi, 4)
    c = scene.wMo[:3, 3]
    q = n_frames // 4
    frames = []
    for i in range(n_frames):
        phase = ("approach", "hold", "occlusion", "light_change")[min(i // q, 3)]
        s = min(1.0, i / max(q - 1, 1))
        dist = 0.9 + (0.45 - 0.9) * (0.5 - 0.5 * np.cos(np.pi * s))  # [m]
        tt = i / fps
        az = az0 + 0.08 * np.sin(0.6 * tt + ph[0])
        el = 0.5 + 0.04 * np.sin(0.5 * tt + ph[1])
        aim = np.array([0.01 * np.sin(0.7 * tt + ph[2]), 0.01 * np.cos(0.4 * tt + ph[3]), 0.0])
        wMc = orbit_pose(scene, dist, az, el, roll=0.02 * np.sin(0.3 * tt), aim=aim)
        light, wMh = 1.0, None
        if phase == "occlusion":
            u = (i - 2 * q) / max(q - 1, 1)  # 0..1: enter, stay, leave
            cover = np.clip(min(u, 1 - u) * 3.0, 0.0, 1.0)  # 0 -> 1 -> 0
            # the hand 12 cm in front of the box, sliding in from the camera's right
            z_c = wMc[:3, 2]
            x_c = wMc[:3, 0]
            lateral = 0.11 - 0.06 * cover  # [m] hand centre right of the box: covers ~35%
            pos = c - 0.12 * z_c + lateral * x_c * (1 - 0.12 / dist)
            R = np.stack([x_c, -z_c, np.cross(x_c, -z_c)], 1)
            wMh = make_pose(R, pos)
        if phase == "light_change":
            u = i - 3 * q
            light = 1.0 + min(u / 5.0, 1.0)  # x2 within 5 frames
        frames.append(SeqFrame(wMc, light, wMh, phase, tt))
    return frames


def corner_error_px(model: BoxModel, K: CameraIntrinsics, cMo: np.ndarray, ref: np.ndarray):
    """Mean image distance [px] of the 8 box corners projected with two poses."""
    a = K.project(model.points @ cMo[:3, :3].T + cMo[:3, 3])
    b = K.project(model.points @ ref[:3, :3].T + ref[:3, 3])
    return float(np.linalg.norm(a - b, axis=1).mean())


def random_placement(scene: BoxScene, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """Box somewhere on the table, camera 0.35-1.0 m away looking at it (box in view)."""
    d = rng.uniform(0.35, 1.0)
    scene.set_box(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0, 2 * np.pi))
    wMc = orbit_pose(
        scene,
        d,
        rng.uniform(0, 2 * np.pi),
        rng.uniform(0.15, 0.8),
        roll=rng.normal(0, 0.05),
        aim=rng.normal(0, 0.03, 3) * d,
    )
    return wMc, d


def _stats(errs: list[tuple[float, float]]) -> dict:
    if not errs:
        nan = float("nan")
        return {
            k: nan for k in ("t_err_mm_median", "t_err_mm_p95", "r_err_deg_median", "r_err_deg_p95")
        } | {"frames": 0}
    t = np.array([e[0] for e in errs]) * 1000.0
    r = np.degrees(np.array([e[1] for e in errs]))
    return {
        "t_err_mm_median": float(np.median(t)),
        "t_err_mm_p95": float(np.percentile(t, 95)),
        "r_err_deg_median": float(np.median(r)),
        "r_err_deg_p95": float(np.percentile(r, 95)),
        "frames": len(errs),
    }


def run(frames: int, seed: int, placements: int = 40) -> dict:
    """Run the benchmark; returns the JSON-ready result."""
    from perception.box_tracker import BoxTracker

    scene = BoxScene()
    K = scene.K
    tracker = BoxTracker(scene.box_model)
    rng = np.random.default_rng(seed)
    init_ok, init_ms = 0, []
    for _ in range(placements):
        wMc, _ = random_placement(scene, rng)
        img = scene.render(wMc)
        tracker.reset()
        t0 = time.perf_counter()
        obs = tracker.process(img, K, 0.0)
        init_ms.append(1000.0 * (time.perf_counter() - t0))
        if obs.cMo is not None:
            ref = scene.cMo(wMc)
            _, dr = pose_error(obs.cMo, ref)
            if corner_error_px(scene.box_model, K, obs.cMo, ref) < 2.0 and dr < np.radians(10):
                init_ok += 1
    scene.set_box(0.0, 0.0, float(rng.uniform(0, 2 * np.pi)))
    tracker.reset()
    seq = sequence(scene, frames, seed)
    track_ms: list[float] = []
    by_phase: dict[str, list] = {"hold": [], "occlusion": [], "light_change": [], "approach": []}
    statuses: dict[str, int] = {}
    lost_then_recovered = 0
    was_lost = False
    for f in seq:
        scene.set_light(f.light)
        scene.set_occluder(f.wMh)
        img = scene.render(f.wMc)
        t0 = time.perf_counter()
        obs = tracker.process(img, K, f.stamp)
        dt = 1000.0 * (time.perf_counter() - t0)
        statuses[obs.status] = statuses.get(obs.status, 0) + 1
        if obs.status == "tracking":
            track_ms.append(dt)
            if was_lost:
                lost_then_recovered += 1
            was_lost = False
        elif obs.status in ("lost", "not_in_view"):
            was_lost = True
        if obs.cMo is not None:
            by_phase[f.phase].append(pose_error(obs.cMo, scene.cMo(f.wMc)))
    scene.close()
    hold = _stats(by_phase["hold"])
    out = {
        "frames": frames,
        "seed": seed,
        "placements": placements,
        "init_success_rate": init_ok / max(placements, 1),
        "init_median_ms": float(np.median(init_ms)) if init_ms else float("nan"),
        "tracking_median_ms": float(np.median(track_ms)) if track_ms else float("nan"),
        "tracking_p95_ms": float(np.percentile(track_ms, 95)) if track_ms else float("nan"),
        **{k: v for k, v in hold.items() if k != "frames"},
        "hold_frames": hold["frames"],
        "approach": _stats(by_phase["approach"]),
        "occlusion": _stats(by_phase["occlusion"]),
        "light_change": _stats(by_phase["light_change"]),
        "statuses": statuses,
        "recoveries": lost_then_recovered,
    }
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=120, help="frames of the tracking sequence")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--placements", type=int, default=40, help="random initialisations")
    parser.add_argument("--out", type=Path, default=None, help="JSON file to write")


def main(args: argparse.Namespace) -> int:
    if args.frames < 8 or args.placements < 1:
        raise ConfigError("--frames must be >= 8 and --placements >= 1")
    res = run(args.frames, args.seed, args.placements)
    rows = [
        ("init success rate", f"{res['init_success_rate']:.3f}"),
        ("init median [ms]", f"{res['init_median_ms']:.1f}"),
        (
            "tracking median / p95 [ms]",
            f"{res['tracking_median_ms']:.1f} / {res['tracking_p95_ms']:.1f}",
        ),
    ]
    for name, st in (
        ("hold 0.45 m", res),
        ("occlusion", res["occlusion"]),
        ("light x2", res["light_change"]),
        ("approach", res["approach"]),
    ):
        rows.append(
            (
                f"{name}: t median / p95 [mm]",
                f"{st['t_err_mm_median']:.2f} / {st['t_err_mm_p95']:.2f}",
            )
        )
        rows.append(
            (
                f"{name}: r median / p95 [deg]",
                f"{st['r_err_deg_median']:.2f} / {st['r_err_deg_p95']:.2f}",
            )
        )
    rows.append(("statuses", json.dumps(res["statuses"])))
    w = max(len(r[0]) for r in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(res, indent=2))
        print(f"wrote {args.out}")
    return 0
