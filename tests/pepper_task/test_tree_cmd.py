"""``pepper-task tree``: the dump files, with and without graphviz."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pepper_task import cli, tree_cmd


def test_tree_command_writes_dot_and_text(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)  # as if graphviz were missing
    assert cli.main(["tree", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "svg/png not written: graphviz's 'dot' is not installed" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mission_tree.dot", "mission_tree.txt"]
    text = (tmp_path / "mission_tree.txt").read_text()
    assert text.splitlines()[0] == "{-} Mission"
    for name in ("1 InitTracker", "2 BaseServo", "3 RaiseArm", "4 HandServo", "6 Deliver"):
        assert name in text
    assert len(text.splitlines()) == 68 and text.endswith("ReleaseBox\n")  # a line per node
    dot = (tmp_path / "mission_tree.dot").read_text()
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
