"""``pepper-task bench hand-tracker``: speed and accuracy of the roundel hand tracker.

Frames come in short sequences of a moving hand plate (0.25-0.6 m from the camera, facing it
within 60 deg, both lighting levels, blur and sensor noise). The first frame of each
sequence is processed by a fresh tracker (the whole-image search, "cold"); the following
frames are tracked. Times are per 320x240 frame on one core (OpenCV limited to one thread);
errors are measured against the pose the frame was rendered at.

Frame source: the synthetic renderer ``tests/perception/synthetic_roundels.py`` (exact
projective geometry, supersampled); the JSON says which source was used.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np

from pepper_task.errors import ConfigError, PepperTaskError

HELP = "measure the roundel hand tracker: detection rate, time per frame, pose error"

_RENDERER = Path(__file__).resolve().parents[2] / "tests" / "perception" / "synthetic_roundels.py"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=400, help="number of frames (default 400)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    parser.add_argument(
        "--sequence", type=int, default=20, help="frames per tracked sequence (default 20)"
    )


def _load_renderer() -> ModuleType:
    if not _RENDERER.is_file():
        raise PepperTaskError(f"synthetic renderer not found at {_RENDERER}")
    spec = importlib.util.spec_from_file_location("synthetic_roundels", _RENDERER)
    if spec is None or spec.loader is None:
        raise PepperTaskError(f"cannot load {_RENDERER}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("synthetic_roundels", mod)
    spec.loader.exec_module(mod)
    return mod


def _sequence(
    syn: ModuleType, rng: np.random.Generator, length: int, cam, layout
) -> list[np.ndarray]:
    """Poses of a plate moving smoothly (<= 4 mm and 1.5 deg per frame), all in view."""
    from servo.frames import exp_rot, make_pose

    M = syn.sample_pose(rng, cam, layout)
    v = rng.uniform(-1.0, 1.0, 3) * 0.004  # [m/frame]
    w = rng.uniform(-1.0, 1.0, 3) * np.radians(1.5)  # [rad/frame]
    poses = [M]
    for _ in range(length - 1):
        N = make_pose(M[:3, :3] @ exp_rot(w), M[:3, 3] + v)
        tilt = np.degrees(np.arccos(-N[:3, 2] @ N[:3, 3] / np.linalg.norm(N[:3, 3])))
        if not (syn.in_view(N, cam, layout) and tilt <= 60.0 and 0.25 <= N[2, 3] <= 0.6):
            v, w = -v, -w  # bounce back into the working volume
            N = make_pose(M[:3, :3] @ exp_rot(w), M[:3, 3] + v)
        M = N
        poses.append(M)
    return poses


def run(frames: int, seed: int, sequence: int = 20) -> dict:
    """Run the benchmark and return the results (the JSON document)."""
    import cv2

    from perception.camera import CameraIntrinsics
    from perception.hand_tracker import HandTracker
    from servo.frames import pose_error

    if frames < 1 or sequence < 2:
        raise ConfigError("--frames must be >= 1 and --sequence >= 2")
    import perception.synthetic as syn
    cv2.setNumThreads(1)
    cam = CameraIntrinsics()
    tracker = HandTracker(cam)
    layout = tracker.config.layout
    rng = np.random.default_rng(seed)
    cold_ms, track_ms, t_err, r_err = [], [], [], []
    n_ok = 0
    done = 0
    while done < frames:
        poses = _sequence(syn, rng, min(sequence, frames - done), cam, layout)
        opt = syn.RenderOptions(
            gain=float(rng.choice([1.0, 0.5])),  # two lighting levels
            background=float(rng.uniform(60, 180)),
            background_texture=float(rng.uniform(0, 20)),
            blur_sigma_px=float(rng.uniform(0.3, 1.0)),
            noise_sigma=float(rng.uniform(1.0, 4.0)),
        )
        tracker.reset()
        for k, M in enumerate(poses):
            img = syn.render_plate(M, cam, layout, opt, rng)
            was_tracking = tracker.tracking
            t0 = time.perf_counter()
            obs = tracker.update(img, cam, stamp=float(done))
            dt = (time.perf_counter() - t0) * 1e3
            if k == 0:
                cold_ms.append(dt)
            elif was_tracking:
                track_ms.append(dt)
            if obs.ok and obs.cMh is not None:
                n_ok += 1
                et, er = pose_error(obs.cMh, M)
                t_err.append(et * 1e3)
                r_err.append(np.degrees(er))
            done += 1

    def q(x: list[float], p: float) -> float:
        return float(np.percentile(x, p)) if x else float("nan")

    return {
        "source": "synthetic",
        "frames": frames,
        "seed": seed,
        "detection_rate": n_ok / frames,
        "tracking_median_ms": q(track_ms, 50),
        "tracking_p95_ms": q(track_ms, 95),
        "cold_median_ms": q(cold_ms, 50),
        "t_err_mm_median": q(t_err, 50),
        "t_err_mm_p95": q(t_err, 95),
        "r_err_deg_median": q(r_err, 50),
        "r_err_deg_p95": q(r_err, 95),
        "tracked_frames": len(track_ms),
        "cold_frames": len(cold_ms),
        "image_size": [cam.width, cam.height],
    }


def main(args: argparse.Namespace) -> int:
    res = run(args.frames, args.seed, args.sequence)
    rows = [
        ("source", res["source"], ""),
        ("detection rate", f"{100 * res['detection_rate']:.2f}", "%"),
        ("tracking median", f"{res['tracking_median_ms']:.3f}", "ms/frame"),
        ("tracking p95", f"{res['tracking_p95_ms']:.3f}", "ms/frame"),
        ("cold search median", f"{res['cold_median_ms']:.3f}", "ms/frame"),
        ("position error median", f"{res['t_err_mm_median']:.3f}", "mm"),
        ("position error p95", f"{res['t_err_mm_p95']:.3f}", "mm"),
        ("orientation error median", f"{res['r_err_deg_median']:.3f}", "deg"),
        ("orientation error p95", f"{res['r_err_deg_p95']:.3f}", "deg"),
    ]
    print(f"hand tracker, {res['frames']} frames, seed {res['seed']}")
    for name, value, unit in rows:
        print(f"  {name:<26} {value:>10} {unit}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(res, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0
