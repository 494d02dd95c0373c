"""``pepper-task tree``: the dump files, with and without graphviz; the tree ``run`` executes."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pepper_task import cli, tree_cmd


def test_tree_command_writes_dot_and_text(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)  # as if graphviz were missing
    assert cli.main(["tree", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err  # the one-line note goes to stderr, as run's does
    assert "svg/png not written: graphviz's 'dot' is not installed" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [".pepper-task", "tree.dot", "tree.txt"]
    text = (tmp_path / "tree.txt").read_text()
    assert text.splitlines()[0] == "{-} Mission"
    for name in ("1 InitTracker", "2 BaseServo", "3 RaiseArm", "4 HandServo", "6 Deliver"):
        assert name in text
    # a line per node, the run's optional motions included
    assert len(text.splitlines()) == 72 and text.endswith("RetractArm\n")
    for name in ("HeadPosture", "StepBack", "StepIn", "RetractArm"):
        assert f"--> {name}\n" in text
    dot = (tmp_path / "tree.dot").read_text()
    assert dot.startswith("digraph") and "GraspRecovery" in dot and '"4 HandServo"' in dot


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz 'dot' not installed")
def test_tree_command_renders_svg_and_png(tmp_path: Path) -> None:
    written = tree_cmd.write_tree(tmp_path)
    assert set(written) == {"txt", "dot", "svg", "png"}
    assert written["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<svg" in written["svg"].read_text()


def test_tree_command_bad_config_is_one_line(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[tree]\ntick_rate_hz = 0\n")
    assert cli.main(["tree", "--out", str(tmp_path / "o"), "--config", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("config: tree.tick_rate_hz: must be > 0, got 0.0")
    assert "\n" not in err


@pytest.mark.parametrize("method", ["pbvs6", "openloop"])
def test_tree_command_dumps_the_tree_run_executes(tmp_path: Path, method: str) -> None:
    """The files ``tree`` writes are the ones a run writes, node for node (a run of 0.5 s
    of sim time writes its tree before ticking)."""
    from pepper_task.config import load_config
    from pepper_task.run_cmd import run_mission

    tree_cmd.write_tree(tmp_path / "tree", seed=4, method=method)
    run_mission(load_config(None), 4, method=method, out=tmp_path / "run", max_time=0.5, gif=False)
    for name in ("tree.txt", "tree.dot"):
        dumped = (tmp_path / "tree" / name).read_text()
        assert dumped == (tmp_path / "run" / name).read_text(), name
    assert ("ReachOpenLoop" in dumped) == (method == "openloop")
