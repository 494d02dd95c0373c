"""The pictures of a run (issue 16): ``mission.mp4`` (the third-person video) and, with
``--rerun``, ``recording.rrd``; none of them, nor the camera GIF, changes the mission."""

from __future__ import annotations

import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from pepper_task.cli import main
from pepper_task.config import ideal_config, load_config
from pepper_task.run_cmd import run_mission
from sim.video_camera import FollowCameraConfig

MAX_TIME = 2.0  # [s] sim time: short missions (init_tracker, then base_servo)


def _last_tick_time(out: Path) -> float:
    lines = (out / "ticks.jsonl").read_text().splitlines()
    return json.loads(lines[-1])["t"]


def test_run_writes_a_decodable_video_and_the_mission_is_unchanged(tmp_path: Path) -> None:
    import imageio.v2 as imageio

    config = load_config(None)
    with_video, without = tmp_path / "video", tmp_path / "no_video"
    report = run_mission(config, 0, out=with_video, max_time=MAX_TIME, gif=False)
    run_mission(config, 0, out=without, max_time=MAX_TIME, gif=False, video=False)
    # the video is rendered from a copy of the state: the ticks are the same, byte for byte
    assert (with_video / "ticks.jsonl").read_bytes() == (without / "ticks.jsonl").read_bytes()
    assert not (without / "mission.mp4").exists()
    assert not (with_video / "mission.partial.mp4").exists()

    camera = FollowCameraConfig()
    t_end = _last_tick_time(with_video)  # the ticks fall on multiples of 0.05 s
    expected = math.floor(t_end / camera.period + 1e-6) + 1  # one at t = 0, then per period
    reader = imageio.get_reader(with_video / "mission.mp4", format="FFMPEG")
    frames = [np.asarray(f) for f in reader]
    fps = reader.get_meta_data()["fps"]
    reader.close()
    assert report["video"] == "mission.mp4"
    assert report["video_frames"] == expected == len(frames)
    assert fps == pytest.approx(1.0 / camera.period, rel=1e-3)
    assert frames[0].shape == (camera.height, camera.width, 3)
    # a picture, not a blank: the scene has contrast, and the caption band is darkened
    assert float(frames[-1].std()) > 20.0
    assert float(frames[-1][:20].mean()) < float(frames[-1][40:].mean())


def _poses(chunks: list, entity: str) -> dict[int, np.ndarray]:
    """sim_time [ns] -> (4, 4) of the Transform3D rows logged at ``entity`` (Clears skipped)."""
    import pyarrow as pa

    out = {}
    for chunk in chunks:
        if chunk.entity_path.lstrip("/") != entity:
            continue
        rb = chunk.to_record_batch()
        if "Transform3D:translation" not in rb.schema.names:  # a chunk of Clears only
            continue
        times = rb.column("sim_time").cast(pa.int64()).to_pylist()
        ps = rb.column("Transform3D:translation").to_pylist()
        Rs = rb.column("Transform3D:mat3x3").to_pylist()
        for t, p, R in zip(times, ps, Rs):
            if p:
                M = np.eye(4)
                M[:3, :3] = np.reshape(R[0], (3, 3), order="F")  # Rerun stores column-major
                M[:3, 3] = p[0]
                out[t] = M
    return out


def test_rerun_recording_loads_back_with_camera_pose_and_status_entities(tmp_path: Path) -> None:
    rr = pytest.importorskip("rerun")

    config = ideal_config()  # every exposure delivered: no drops or jitter on the link
    report = run_mission(
        config, 0, out=tmp_path, max_time=MAX_TIME, gif=False, video=False, rerun=True
    )
    rows: Counter[str] = Counter()
    timelines: set[str] = set()
    chunks = rr.chunk.RrdReader(tmp_path / "recording.rrd").stream().to_chunks()
    for chunk in chunks:
        rows[chunk.entity_path.lstrip("/")] += chunk.num_rows
        timelines.update(chunk.timeline_names)
    ticks = len((tmp_path / "ticks.jsonl").read_text().splitlines())
    t_end = _last_tick_time(tmp_path)
    cam = config.world.world_config(0).bottom_camera
    # every exposure available by the last tick (stamp + latency <= t_end) is logged once
    exposures = math.floor((t_end - cam.latency) * cam.fps + 1e-6) + 1

    assert report["recording"] == "recording.rrd"
    assert "sim_time" in timelines
    assert rows["camera/bottom"] == exposures
    for name in ("base", "camera_bottom", "box", "hand", "person"):
        assert rows[f"world/true/{name}"] == ticks, name
    assert rows["world/estimated/base"] == ticks
    assert rows["world/estimated/base/camera_bottom"] == ticks
    for name in ("box", "hand", "person"):  # a pose or a Clear on every tick
        assert rows[f"world/estimated/base/camera_bottom/{name}"] == ticks, name
    status = [p for p in rows if p.startswith("tree/")]
    assert "tree/Mission" in status and len(status) >= 40
    assert all(rows[p] == ticks for p in status)
    assert rows["commands/base/vx"] == ticks
    assert 0 < rows["errors/base_t"] < ticks  # measured only once the base servo runs

    # the frames compose: the estimated box (odometry, the controller's model, the tracker)
    # lies near the true box at the last tick; the true box stands on the table (z of ticks)
    est = "world/estimated/base"
    wMb, bMc = _poses(chunks, est), _poses(chunks, f"{est}/camera_bottom")
    cMo, wMo = _poses(chunks, f"{est}/camera_bottom/box"), _poses(chunks, "world/true/box")
    last = max(cMo)
    wMo_est = wMb[last] @ bMc[last] @ cMo[last]
    first_eval = json.loads((tmp_path / "ticks.jsonl").read_text().splitlines()[0])["eval"]
    np.testing.assert_allclose(wMo[min(wMo)][2, 3], first_eval["box_z"], atol=1e-4)
    # (within the tracker's error and the model's camera mount error: 2-4 cm measured)
    np.testing.assert_allclose(wMo_est[:3, 3], wMo[last][:3, 3], atol=0.05)


def test_recordings_are_off_by_default_and_do_not_change_the_ticks(tmp_path: Path) -> None:
    """The camera GIF and Rerun read what the controller was given, drawing nothing: under
    ``pepper`` a read of the robot puts a frame on the link and draws drops, exposure and
    encoder noise from the episode's RNG (seed 6 parted at t = 1.3 s when they read it)."""
    pytest.importorskip("rerun")
    config = load_config(None)  # the pepper profile: drops, jitter, exposure, encoder noise
    a, b = tmp_path / "a", tmp_path / "b"
    run_mission(config, 6, out=a, max_time=MAX_TIME, gif=False, video=False)
    report = run_mission(config, 6, out=b, max_time=MAX_TIME, gif=True, video=False, rerun=True)
    assert not (a / "recording.rrd").exists() and not (a / "camera.gif").exists()
    assert report["recording"] == "recording.rrd"
    assert (b / "recording.rrd").stat().st_size > 10_000
    assert (b / "camera.gif").stat().st_size > 1_000 and "gif_error" not in report
    assert _last_tick_time(a) >= MAX_TIME - 0.05
    assert (a / "ticks.jsonl").read_bytes() == (b / "ticks.jsonl").read_bytes()


def test_rerun_without_the_sdk_is_one_line_and_exit_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    out = tmp_path / "run"
    assert main(["run", "--rerun", "--max-time", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert "--rerun needs rerun-sdk" in err[0] and "pip install" in err[0]
    assert not out.exists()  # refused before any work


def test_no_video_skips_the_video(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(
        ["run", "--no-video", "--no-gif", "--quiet", "--max-time", "0.5", "--out", str(out)]
    ) in (0, 1)
    report = json.loads((out / "report.json").read_text())
    assert not (out / "mission.mp4").exists()
    assert "video" not in report and "video_frames" not in report


def _small_video(out: Path):
    """(world, video, feed): a seed-0 world, a 64x48 MissionVideo of it into ``out`` taking
    a frame every control period, and ``feed(n)`` handing it ``n`` frames."""
    from pepper_task.video import MissionVideo
    from sim.video_camera import FollowCamera
    from sim.world import World, WorldConfig

    world = World(WorldConfig(seed=0))
    camera = FollowCamera(world, FollowCameraConfig(width=64, height=48, period=0.05))
    video = MissionVideo(out, camera, lambda stage, errors: "")

    def feed(n: int) -> None:
        for _ in range(n):
            video(None, world.time, "base_servo", {})
            world.step_control()

    return world, video, feed


def test_a_video_worker_that_dies_costs_the_video_not_the_run(tmp_path: Path) -> None:
    """The video renders in a process of its own (pepper_task/video.py): when it dies
    mid-run the next frame's hand-over fails, the video stops there and finish() reports
    the error (and the frames handed over) instead of raising; the cut video keeps its
    partial name."""
    world, video, feed = _small_video(tmp_path)
    feed(3)
    video._flush(wait=True)  # the worker is spawned from a thread; the frames waited for it
    assert video.frames == 3 and not video.error
    video._worker.kill()
    video._worker.join()
    feed(3)  # a closed pipe: one error, no raise
    result = video.finish()
    assert "video_error" in result and "BrokenPipeError" in result["video_error"]
    assert result["video_frames"] == 3
    assert not (tmp_path / "mission.mp4").exists()
    world.close()


def test_a_video_worker_that_cannot_start_costs_the_video_not_the_run(tmp_path, monkeypatch):
    """The worker is spawned from a thread while the mission goes on; when the spawn fails
    the frames waiting for it are dropped, later frames are not taken, and finish() reports
    why (no partial file, no raise)."""
    import multiprocessing

    class NoSpawn:
        def __init__(self, *args, **kwargs):
            raise OSError("no processes left")

    ctx = multiprocessing.get_context("spawn")
    monkeypatch.setattr(ctx, "Process", NoSpawn)
    world, video, feed = _small_video(tmp_path)
    feed(3)
    result = video.finish()
    assert result["video_error"] == "video worker not started: OSError: no processes left"
    assert result["video_frames"] == 0 and video._pending == []
    assert not list(tmp_path.iterdir())
    world.close()


def _niceness_within(pid: int, expected: int, seconds: float = 60.0) -> int:
    """The niceness of process ``pid`` once it is ``expected`` (or the last seen after
    ``seconds`` of wall time: the worker sets its own at its start)."""
    import os
    import time

    deadline = time.monotonic() + seconds
    while True:
        nice = os.getpriority(os.PRIO_PROCESS, pid)
        if nice == expected or time.monotonic() > deadline:
            return nice
        time.sleep(0.05)


def test_the_picture_workers_run_below_the_mission(tmp_path: Path) -> None:
    """The video's and the plots' processes take OUTPUT_WORKER_NICENESS steps of niceness
    (capped at Linux's 19) on top of the run's own, so that the mission's threads get the
    cores first (pepper_task.outputs.as_output_worker); the run itself keeps its own."""
    import os

    from pepper_task.outputs import OUTPUT_WORKER_NICENESS
    from pepper_task.plots import PlotWorker

    own = os.getpriority(os.PRIO_PROCESS, 0)
    expected = min(own + OUTPUT_WORKER_NICENESS, 19)
    world, video, feed = _small_video(tmp_path)
    feed(2)
    video._flush(wait=True)
    assert _niceness_within(video._worker.pid, expected) == expected
    with PlotWorker() as plots:
        assert _niceness_within(plots._proc.pid, expected) == expected
    assert video.finish()["video_frames"] == 2
    assert os.getpriority(os.PRIO_PROCESS, 0) == own
    world.close()
