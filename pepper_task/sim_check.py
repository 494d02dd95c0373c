"""``pepper-task sim-check``: render the robot's views and measure simulation speed."""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from core.errors import ConfigError
from pepper_task.outputs import prepare_out_dir

HELP = "render the bottom-camera, depth and third-person views to PNG; print physics speed"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out/sim-check"), help="output directory")
    parser.add_argument("--seed", type=int, default=0, help="world seed")
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated seconds to time")
    parser.add_argument("--overwrite", action="store_true", help="clear a non-empty --out first")


def validate(args: argparse.Namespace) -> None:
    """ConfigError (one line) on a bad option, before anything is built or written."""
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    if not (math.isfinite(args.seconds) and 0 < args.seconds <= 3600):
        raise ConfigError(f"--seconds must be in (0, 3600] s, got {args.seconds}")


def main(args: argparse.Namespace) -> int:
    from pepper_task.gl import configure_headless_gl

    configure_headless_gl()
    import imageio.v2 as imageio

    from sim.robot import SimRobot
    from sim.world import World, WorldConfig

    validate(args)
    out: Path = prepare_out_dir(args.out, args.overwrite)
    world = World(WorldConfig(seed=args.seed, initial_joints={"HeadPitch": 0.35}))
    robot = SimRobot(world)
    rng = np.random.default_rng(args.seed)
    n = round(args.seconds / world.config.control_dt)
    t0 = time.perf_counter()
    for _ in range(n):
        robot.set_joint_velocities(
            {
                "RShoulderPitch": float(rng.uniform(-0.3, 0.3)),
                "HeadYaw": float(rng.uniform(-0.2, 0.2)),
            }
        )
        robot.advance()
    wall = time.perf_counter() - t0
    robot.stop()
    rtf = args.seconds / wall
    steps_per_s = n * world.substeps / wall
    # render timing: colour 320x240 and depth 160x120, fresh state each time
    times_rgb, times_depth = [], []
    for _ in range(10):
        world.step_control()
        t = time.perf_counter()
        rgb = world.render_now("CameraBottom")
        times_rgb.append(time.perf_counter() - t)
        t = time.perf_counter()
        depth = world.render_now("CameraDepth", depth=True)
        times_depth.append(time.perf_counter() - t)
    lo, hi = world.config.depth_range
    depth = np.where((depth >= lo) & (depth <= hi), depth, 0.0)
    view = world.render_now("overview", 640, 480, robot_view=False)
    imageio.imwrite(out / "bottom_camera.png", rgb)
    d8 = np.zeros(depth.shape, np.uint8)
    valid = depth > 0
    d8[valid] = np.clip(255 * (1 - (depth[valid] - lo) / (hi - lo)), 1, 255).astype(np.uint8)
    imageio.imwrite(out / "depth_camera.png", d8)
    imageio.imwrite(out / "third_person.png", view)
    world.close()
    print(
        f"physics: {steps_per_s:.0f} steps/s of {world.config.physics_dt * 1e3:.1f} ms, "
        f"real-time factor {rtf:.1f} (control {world.config.control_dt * 1e3:.0f} ms, no rendering)"
    )
    print(f"render CameraBottom 320x240: median {np.median(times_rgb) * 1e3:.1f} ms/frame")
    print(f"render CameraDepth 160x120: median {np.median(times_depth) * 1e3:.1f} ms/frame")
    print(f"warnings: {world.warnings() or 'none'}")
    print(
        f"wrote {out / 'bottom_camera.png'}, {out / 'depth_camera.png'}, {out / 'third_person.png'}"
    )
    return 0
