"""Configuration: defaults equal default.toml, strict keys and types, one-line errors."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import tomllib

from pepper_task.config import (
    DEFAULT_TOML,
    Config,
    ServoConfig,
    TreeConfig,
    load_config,
    parse_config,
    with_overrides,
)
from pepper_task.errors import ConfigError


def test_default_toml_loads_to_the_defaults() -> None:
    assert load_config(DEFAULT_TOML) == Config()
    assert load_config(None) == Config()
    # every default is spelled out in the file, nothing is left implicit
    assert tomllib.loads(DEFAULT_TOML.read_text()) == Config().to_dict()


def test_thesis_defaults() -> None:
    cfg = Config()
    assert cfg.tree.tick_rate_hz == 20.0
    assert math.isclose(cfg.tree.tick_period, 0.05)
    hand = cfg.servo.hand
    assert (hand.gain.lambda_0, hand.gain.lambda_inf, hand.gain.lambda_slope) == (0.02, 0.07, 3.0)
    assert hand.stop_translation == 0.001
    assert math.isclose(hand.stop_rotation, math.radians(1.0), rel_tol=1e-12)
    base = cfg.servo.base.gain
    assert (base.lambda_0, base.lambda_inf, base.lambda_slope) == (0.02, 0.03, 3.0)


def test_partial_file_keeps_other_defaults(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[tree]\ntick_rate_hz = 10\n[tree.retries]\ngrasp = 5\n")
    cfg = load_config(path)
    assert cfg.tree.tick_rate_hz == 10.0 and isinstance(cfg.tree.tick_rate_hz, float)
    assert cfg.tree.retries.grasp == 5 and cfg.tree.retries.follow == 3
    assert cfg.servo == ServoConfig()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[tree]\ntick_hz = 3", "f.toml: config: unknown key 'tree.tick_hz' (known: "),
        ("[world]\nx = 1", "f.toml: config: unknown key 'world' (known: mission, servo, tree)"),
        (
            '[tree.timeouts]\nbase_servo = "ten"',
            "f.toml: config: tree.timeouts.base_servo: expected a number, got 'ten' (str)",
        ),
        ("[tree]\ntick_rate_hz = -1", "f.toml: config: tree.tick_rate_hz: must be > 0, got -1.0"),
        ("[tree.retries]\ngrasp = 1.5", "tree.retries.grasp: expected an integer, got 1.5"),
        ("[tree.retries]\ngrasp = true", "tree.retries.grasp: expected an integer, got True"),
        ("[servo.hand.gain]\nlambda_0 = 0", "servo.hand.gain.lambda_0: must be > 0, got 0.0"),
        ("tree = 3", "config: tree: expected a table, got 3 (int)"),
        ("[tree]\nwatch_grasp_while_delivering = 1", "expected true or false, got 1 (int)"),
        ("x = ", "f.toml: invalid TOML"),
    ],
)
def test_bad_input_is_one_clear_line(text: str, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_config(text, "f.toml")
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_config(tmp_path / "nope.toml")


def test_sections_are_frozen_and_validated() -> None:
    cfg = TreeConfig()
    with pytest.raises(AttributeError):
        cfg.tick_rate_hz = 5.0  # type: ignore[misc]
    with pytest.raises(ConfigError, match="camera_timeout: must be > 0 s"):
        TreeConfig(camera_timeout=0.0)


def test_round_trip_and_overrides() -> None:
    cfg = with_overrides(Config(), {"tree.tick_rate_hz": 10, "servo.hand.stop_translation": 0.004})
    assert Config.from_dict(cfg.to_dict()) == cfg
    assert cfg.tree.tick_rate_hz == 10.0 and cfg.servo.hand.stop_translation == 0.004
    with pytest.raises(ConfigError, match=r"unknown key 'tree\.nope'"):
        with_overrides(Config(), {"tree.nope": 1})
