"""The run's plots drawn by the plot worker process (pepper_task.plots.PlotWorker)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pepper_task.plots import PlotData, PlotWorker, write_plots

JOINTS = ["HeadYaw", "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll", "RWristYaw"]


def _data(n: int = 120) -> PlotData:
    t = list(np.arange(n) * 0.05)
    stages = ["base_servo"] * (n // 2) + ["hand_servo"] * (n - n // 2)
    series: dict[str, list[float]] = {"t": t}
    for prefix in ("base", "hand", "follow"):
        series[f"{prefix}_t"] = list(np.linspace(0.1, 0.001, n))
        series[f"{prefix}_r"] = list(np.linspace(0.2, 0.01, n))
    rng = np.random.default_rng(0)
    qdot = [rng.normal(0, 0.1, len(JOINTS)) for _ in range(n)]
    vbase = [rng.normal(0, 0.05, 3) for _ in range(n)]
    return PlotData(series, stages, qdot, vbase, JOINTS)


def test_the_worker_draws_the_same_files_as_drawing_in_process(tmp_path: Path) -> None:
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    data = _data()
    expected = write_plots(here, data)
    worker = PlotWorker()
    try:
        written = worker.draw(there, data)
    finally:
        worker.close()
    assert written == expected == ["plot_base_servo.png", "plot_hand_servo.png", "plot_mission.png"]
    for name in written:
        assert (there / name).read_bytes() == (here / name).read_bytes()


def test_a_dead_worker_falls_back_to_drawing_in_process(tmp_path: Path) -> None:
    worker = PlotWorker()
    assert worker._proc is not None
    worker._proc.kill()
    worker._proc.join()
    written = worker.draw(tmp_path, _data())
    assert len(written) == 3 and all((tmp_path / n).stat().st_size > 1000 for n in written)


def test_a_drawing_error_in_the_worker_is_raised_with_its_message(tmp_path: Path) -> None:
    worker = PlotWorker()
    with pytest.raises(RuntimeError, match="FileNotFoundError"):
        worker.draw(tmp_path / "missing" / "dir", _data())
    assert worker._proc is None  # ended after its one request
