"""The run's plots drawn by the plot worker process (pepper_task.plots.PlotWorker)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from pepper_task.plots import (
    PlotData,
    PlotWorker,
    StagePlotFeed,
    stage_fingerprint,
    write_plots,
    write_stage_plot,
)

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


def _scaled(data: PlotData, factor: float) -> PlotData:
    """``data`` with every task error scaled: other figures from the same ticks."""
    series = {k: (v if k == "t" else [factor * x for x in v]) for k, v in data.series.items()}
    return PlotData(series, data.series_stage, data.qdot, data.vbase, data.joint_names)


def test_a_stage_drawn_early_is_kept_unless_its_stage_ran_again(tmp_path: Path) -> None:
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    final = _data()
    early = _scaled(final, 2.0)  # same ticks, other values: what the early figure shows
    again = PlotData(  # base_servo ran again after hand_servo: one tick more
        {k: [*v, v[-1] + 0.05 if k == "t" else v[-1]] for k, v in final.series.items()},
        [*final.series_stage, "base_servo"],
        [*final.qdot, final.qdot[-1]],
        [*final.vbase, final.vbase[-1]],
        final.joint_names,
    )
    worker = PlotWorker()
    try:
        worker.submit_stage(there, "base_servo", early)
        worker.submit_stage(there, "hand_servo", early)
        assert worker.draw(there, final) == write_plots(here, final)
        kept = (there / "plot_base_servo.png").read_bytes()
    finally:
        worker.close()
    assert kept != (here / "plot_base_servo.png").read_bytes()  # not the final data's figure
    write_stage_plot(here, early, "base_servo")
    assert kept == (here / "plot_base_servo.png").read_bytes()  # the early figure, kept
    worker = PlotWorker()
    try:
        worker.submit_stage(there, "base_servo", early)
        worker.draw(there, again)
    finally:
        worker.close()
    write_stage_plot(here, again, "base_servo")
    assert (there / "plot_base_servo.png").read_bytes() == (
        here / "plot_base_servo.png"
    ).read_bytes()
    assert stage_fingerprint(again, "base_servo") != stage_fingerprint(early, "base_servo")


def test_the_stage_feed_hands_each_servo_stage_over_when_it_ends() -> None:
    handed: list[tuple[str, int]] = []

    class Plotter:
        def submit_stage(self, out: Path, label: str, data: PlotData) -> None:
            handed.append((label, len(data.series_stage)))

    recorder = SimpleNamespace(
        series={"t": []},
        series_stage=[],
        qdot=[],
        vbase=[],
        robot=SimpleNamespace(joint_names=list),
    )
    feed = StagePlotFeed(Plotter(), Path("out"), recorder)  # type: ignore[arg-type]
    stages = ["init_tracker", "base_servo", "base_servo", "raise_arm", "hand_servo",
              "close_and_lift", "hand_servo", "close_and_lift", "deliver", "deliver"]  # fmt: skip
    for i, stage in enumerate(stages):
        recorder.series["t"].append(0.05 * i)
        recorder.series_stage.append(stage)
        feed(None, 0.05 * i, stage, {})
    # base_servo at the arm raise, hand_servo at each close; deliver is the run's end's
    assert handed == [("base_servo", 4), ("hand_servo", 6), ("hand_servo", 8)]
