"""No traceback for any command-line or configuration input (issue 16), by Hypothesis.

Every subcommand's parser is driven with one generated option value at a time, and the TOML
loader with one generated value at a generated key path. Each command's work after parsing
and validation is stubbed (it raises :class:`Stubbed`, an AppError: exit 1, one line), so no
mission or benchmark runs; what is checked is the path a user's input takes up to the work:
exit 0, 1 or 2, exactly one line on stderr that names the option or key path at fault, and
no traceback. Fixed seed, bounded examples.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import math
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from core.errors import ConfigError
from pepper_task import cli
from pepper_task.config import Config, parse_config
from pepper_task.errors import AppError

SETTINGS = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


class Stubbed(AppError):
    """The command got past parsing and validation: its work is not run in this test."""


def _stub(*args: Any, **kwargs: Any) -> Any:
    raise Stubbed("stub: the work would start here")


@pytest.fixture
def stubbed_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Stop every command just after validation, before it builds a world or runs trials."""
    import sim.world
    from pepper_task import mission, run_cmd

    monkeypatch.setattr(run_cmd, "_run", _stub)
    monkeypatch.setattr(mission, "build_setup", _stub)  # tree
    monkeypatch.setattr(sim.world, "World", _stub)  # sim-check
    for module, _ in cli.BENCHMARKS.values():
        monkeypatch.setattr(importlib.import_module(module), "main", _stub)


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _commands() -> dict[tuple[str, ...], list[argparse.Action]]:
    """Every (sub)command and its options but --help and --out (the test's own folder)."""
    out: dict[tuple[str, ...], list[argparse.Action]] = {}
    for name in cli.COMMANDS:
        parser = _subparsers(cli.build_parser([name]))[name]
        out[(name,)] = parser._actions
    for name in cli.BENCHMARKS:
        bench = _subparsers(_subparsers(cli.build_parser(["bench", name]))["bench"])[name]
        out[("bench", name)] = bench._actions
    skip = {"--help", "--out", "--viewer"}  # --viewer would try to open a window
    return {
        k: [a for a in v if a.option_strings and not skip & set(a.option_strings)]
        for k, v in out.items()
    }


COMMAND_OPTIONS = _commands()

NUMBERS = st.one_of(
    st.integers(-(10**9), 10**9).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "-0", "1e400", "0x10", "", " ", "--", "1,5"]),
)
TEXT = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=12)


@st.composite
def command_lines(draw: st.DrawFn) -> tuple[list[str], str]:
    """A command with one option given a generated value: (argv without --out, option)."""
    command = draw(st.sampled_from(sorted(COMMAND_OPTIONS)))
    action = draw(st.sampled_from(COMMAND_OPTIONS[command]))
    option = action.option_strings[-1]
    if action.nargs == 0:
        return [*command, option], option
    values = [NUMBERS, TEXT]
    if action.choices:
        values.append(st.sampled_from([str(c) for c in action.choices]))
    value = draw(st.one_of(values))
    return [*command, f"{option}={value}"], option


def _call(argv: list[str]) -> tuple[int, list[str]]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse's own exit (usage errors): still our code
            code = int(exc.code or 0)
    return code, err.getvalue().strip().splitlines()


@seed(16)
@SETTINGS
@given(case=command_lines())
def test_every_option_value_is_exit_0_1_2_and_one_line(
    case: tuple[list[str], str], stubbed_work: None
) -> None:
    argv, option = case
    with tempfile.TemporaryDirectory() as scratch:
        code, err = _call([*argv, "--out", str(Path(scratch) / "out")])
    assert code in (0, 1, 2), (argv, code, err)
    assert not any("Traceback" in line for line in err), err
    if code == 0:
        return
    assert len(err) == 1, (argv, err)
    if code == 2:
        assert option in err[0] or "config" in err[0], (argv, err)
    else:
        assert "stub: the work would start here" in err[0], (argv, err)


def _leaves(data: dict[str, Any], prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    for key, value in data.items():
        if isinstance(value, dict) and value:
            out.extend(_leaves(value, (*prefix, key)))
        else:
            out.append((*prefix, key))
    return out


KEY_PATHS = sorted(_leaves(Config().to_dict()))
TOML_VALUES = st.one_of(
    st.integers(-(10**12), 10**12).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda v: (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    ),
    st.booleans().map(lambda b: "true" if b else "false"),
    TEXT.map(lambda s: '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'),
    st.lists(st.floats(-10, 10, allow_nan=False).map(repr), max_size=4).map(
        lambda xs: "[" + ", ".join(xs) + "]"
    ),
    st.sampled_from(["[]", "[[]]", "{}", '["x"]', "[1, 2, 3]", "[[0.3, 3.0]]", "-1.2", "nan"]),
)


def _toml(path: tuple[str, ...], literal: str) -> str:
    table = ".".join(f'"{p}"' for p in path[:-1])
    head = f"[{table}]\n" if table else ""
    return f'{head}"{path[-1]}" = {literal}\n'


@seed(16)
@SETTINGS
@given(path=st.sampled_from(KEY_PATHS), literal=TOML_VALUES)
def test_every_toml_value_loads_or_names_its_key_path(
    path: tuple[str, ...], literal: str, stubbed_work: None, tmp_path: Path
) -> None:
    text = _toml(path, literal)
    try:
        parse_config(text)
    except ConfigError as exc:
        message = str(exc)
        assert "\n" not in message.strip()
        assert ".".join(path) in message or "invalid TOML" in message, (text, message)
    config = tmp_path / "c.toml"
    config.write_text(text, encoding="utf-8")
    with tempfile.TemporaryDirectory() as scratch:
        code, err = _call(["run", "--config", str(config), "--out", f"{scratch}/out"])
    assert code in (1, 2) and len(err) == 1 and "Traceback" not in err[0], (text, err)
    assert code == 1 or ".".join(path) in err[0] or "invalid TOML" in err[0], (text, err)
