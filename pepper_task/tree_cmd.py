"""``pepper-task tree``: draw the mission tree (txt, dot, svg, png) without running it.

The tree is the very one ``pepper-task run`` executes for the same configuration, seed and
method: the same wiring builds it (:func:`pepper_task.mission.build_setup`, which makes the
seeded world and the controller's modules but ticks nothing), and the same
:func:`write_tree_files` writes ``tree.{txt,dot,svg,png}`` (svg and png need graphviz's
``dot``).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import py_trees

from core.errors import ConfigError
from pepper_task.config import load_config
from pepper_task.outputs import prepare_out_dir
from trees.stages import METHODS

HELP = (
    "draw the mission behaviour tree (txt, dot, svg, png) that `run` executes, without running it"
)

NAME = "tree"  # file stem of the outputs, the same in a run's folder


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--out DIR`` (default out/tree), ``--config FILE``, ``--seed N``, ``--method M``."""
    parser.add_argument(
        "--out", type=Path, default=Path("out/tree"), help="output directory (default: out/tree)"
    )
    parser.add_argument(
        "--config", type=Path, default=None, help="TOML configuration (default: the defaults)"
    )
    parser.add_argument("--seed", type=int, default=None, help="episode seed (default: config)")
    parser.add_argument(
        "--method", choices=METHODS, default="pbvs6", help="hand stage method (as for run)"
    )
    parser.add_argument("--overwrite", action="store_true", help="clear a non-empty --out first")


def write_tree_files(root: py_trees.behaviour.Behaviour, out: Path) -> dict[str, Path]:
    """Write ``tree.txt`` and ``tree.dot`` (and ``tree.svg``/``tree.png`` when graphviz's
    ``dot`` is installed) into ``out``; returns them by extension."""
    return start_tree_files(root, out)()


def start_tree_files(
    root: py_trees.behaviour.Behaviour, out: Path
) -> Callable[[], dict[str, Path]]:
    """:func:`write_tree_files` with graphviz running in the background: ``tree.txt`` and
    ``tree.dot`` are written now, ``dot`` is started for the svg and the png, and the
    returned function waits for it and returns the files by extension (``pepper-task run``
    lets ``dot``, ~1 s of CPU, run beside the mission)."""
    written = {"txt": out / f"{NAME}.txt", "dot": out / f"{NAME}.dot"}
    text = py_trees.display.ascii_tree(root, show_status=False)
    written["txt"].write_text(text.rstrip("\n") + "\n", encoding="utf-8")
    written["dot"].write_text(py_trees.display.dot_tree(root).to_string(), encoding="utf-8")
    procs: dict[str, tuple[subprocess.Popen, Path]] = {}
    if shutil.which("dot") is not None:
        for ext in ("svg", "png"):
            path = out / f"{NAME}.{ext}"
            cmd = ["dot", f"-T{ext}", str(written["dot"]), "-o", str(path)]
            try:
                procs[ext] = (
                    subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
                    path,
                )
            except OSError:
                continue

    def finish() -> dict[str, Path]:
        for ext, (proc, path) in procs.items():
            if proc.wait() == 0:
                written[ext] = path
        procs.clear()
        return written

    return finish


GRAPHVIZ_MISSING = (
    "svg/png not written: graphviz's 'dot' is not installed "
    "(apt-get install graphviz, or `make setup` as root)"
)


def write_tree(
    out: Path,
    config_path: Path | None = None,
    seed: int | None = None,
    method: str = "pbvs6",
    overwrite: bool = False,
) -> dict[str, Path]:
    """Build the run's tree for ``config_path``/``seed``/``method`` and write its files."""
    from pepper_task.mission import build_setup

    config = load_config(config_path)
    if seed is not None and seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {seed}")
    prepare_out_dir(out, overwrite)
    setup = build_setup(config, config.mission.seed if seed is None else seed, method)
    try:
        return write_tree_files(setup.root, out)
    finally:
        setup.world.close()


def main(args: argparse.Namespace) -> int:
    """Write the files and list them; one line if svg/png could not be made."""
    written = write_tree(args.out, args.config, args.seed, args.method, args.overwrite)
    for path in written.values():
        print(f"wrote {path}")
    if "svg" not in written:
        print(f"pepper-task tree: {GRAPHVIZ_MISSING}", file=sys.stderr)
    return 0
