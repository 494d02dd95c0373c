"""The ``pepper-task`` command line.

Each subcommand lives in its own module exposing ``HELP`` (one line), ``add_arguments(parser)``
and ``main(args) -> int``. A subcommand whose module is not installed is simply not offered.
Errors the project raises on purpose (:class:`~pepper_task.errors.PepperTaskError`) become one
line on stderr: exit 2 for bad input (:class:`~pepper_task.errors.ConfigError`), 1 otherwise.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from collections.abc import Sequence

from pepper_task.errors import ConfigError, PepperTaskError

# name -> module; "bench" subcommands are nested under ``pepper-task bench``.
COMMANDS: dict[str, str] = {
    "run": "pepper_task.run_cmd",
    "tree": "pepper_task.tree_cmd",
    "sim-check": "pepper_task.sim_check",
}
BENCHMARKS: dict[str, str] = {
    "servo": "pepper_task.bench.servo",
    "hand-tracker": "pepper_task.bench.hand_tracker",
    "box-tracker": "pepper_task.bench.box_tracker",
    "person": "pepper_task.bench.person",
    "mission": "pepper_task.bench.mission",
}


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage as one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _available(table: dict[str, str]) -> dict[str, str]:
    out = {}
    for name, module in table.items():
        try:
            found = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:
            found = False
        if found:
            out[name] = module
    return out


def _add(sub: argparse._SubParsersAction, name: str, module_name: str) -> None:
    module = importlib.import_module(module_name)
    parser = sub.add_parser(name, help=module.HELP, description=module.HELP)
    module.add_arguments(parser)
    parser.set_defaults(_main=module.main)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pepper-task", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, module in _available(COMMANDS).items():
        _add(sub, name, module)
    benches = _available(BENCHMARKS)
    if benches:
        bench = sub.add_parser("bench", help="measure a module or the whole mission")
        bench_sub = bench.add_subparsers(dest="benchmark", required=True, parser_class=_Parser)
        for name, module in benches.items():
            _add(bench_sub, name, module)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from pepper_task.gl import configure_headless_gl

    configure_headless_gl()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._main(args) or 0)
    except ConfigError as exc:
        print(f"pepper-task: error: {exc}", file=sys.stderr)
        return 2
    except PepperTaskError as exc:
        print(f"pepper-task: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("pepper-task: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
