"""``pepper-task tree``: draw the mission tree (dot, svg, png, text) without running it."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import py_trees

from pepper_task.config import load_config
from pepper_task.errors import AppError
from trees.mission import build_mission_tree, unwired_modules

HELP = "draw the mission behaviour tree (dot, svg, png, ascii txt) without running it"

NAME = "mission_tree"  # file stem of the outputs


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--out DIR`` (default out/tree) and ``--config FILE``."""
    parser.add_argument(
        "--out", type=Path, default=Path("out/tree"), help="output directory (default: out/tree)"
    )
    parser.add_argument(
        "--config", type=Path, default=None, help="TOML configuration (default: the defaults)"
    )


def write_tree(out: Path, config_path: Path | None = None) -> dict[str, Path]:
    """Write the tree's files into ``out``; returns them by extension (svg/png need ``dot``)."""
    config = load_config(config_path)
    root = build_mission_tree(unwired_modules(), config.tree, clock=lambda: 0.0)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise AppError(f"cannot create output directory {out}: {exc.strerror}") from None
    graph = py_trees.display.dot_tree(root)
    written: dict[str, Path] = {}
    text = py_trees.display.ascii_tree(root, show_status=False)
    written["txt"] = out / f"{NAME}.txt"
    written["txt"].write_text(text.rstrip("\n") + "\n", encoding="utf-8")
    written["dot"] = out / f"{NAME}.dot"
    written["dot"].write_text(graph.to_string(), encoding="utf-8")
    if shutil.which("dot") is not None:
        for ext in ("svg", "png"):
            path = out / f"{NAME}.{ext}"
            graph.write(str(path), format=ext)
            written[ext] = path
    return written


def main(args: argparse.Namespace) -> int:
    """Write the files and list them; one line if svg/png could not be made."""
    written = write_tree(args.out, args.config)
    for path in written.values():
        print(f"wrote {path}")
    if "svg" not in written:
        print(
            "svg/png not written: graphviz's 'dot' is not installed "
            "(apt-get install graphviz, or `make setup` as root)"
        )
    return 0
