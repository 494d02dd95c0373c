"""Configuration: defaults equal default.toml, strict keys and types, one-line errors."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import tomllib

from core.errors import ConfigError
from pepper_task.config import (
    DEFAULT_TOML,
    Config,
    TreeConfig,
    WorldSection,
    load_config,
    mission_servo_defaults,
    parse_config,
    with_overrides,
)
from servo.config import TUNED_BASE_GAIN, TUNED_HAND_GAIN, ServoConfig, ServoDofs


def test_default_toml_loads_to_the_defaults() -> None:
    assert load_config(DEFAULT_TOML) == Config()
    assert load_config(None) == Config()
    # every default is spelled out in the file, nothing is left implicit
    assert tomllib.loads(DEFAULT_TOML.read_text()) == Config().to_dict()


def test_thesis_defaults() -> None:
    cfg = Config()
    assert cfg.tree.tick_rate_hz == 20.0
    assert math.isclose(cfg.tree.tick_period, 0.05)
    # the servo section is servo.config.ServoConfig with the gains tuned in the MuJoCo world
    assert isinstance(cfg.servo, ServoConfig)
    assert cfg.servo.hand.gain == TUNED_HAND_GAIN and cfg.servo.base.gain == TUNED_BASE_GAIN
    assert cfg.servo.hand.dofs is ServoDofs.ARM_BASE_YAW  # thesis 7.2: the 6-DOF servo
    assert cfg.servo.hand_stop.translation == 0.004  # thesis table 7.1: 4 mm
    assert math.isclose(cfg.servo.hand_stop.rotation, math.radians(3.0), rel_tol=1e-12)
    assert cfg.world == WorldSection() and cfg.world.calibration_scale == 1.0
    assert cfg.world.robot_distance_range == (0.4, 0.8)


def test_partial_file_keeps_other_defaults(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[tree]\ntick_rate_hz = 10\n[tree.retries]\ngrasp = 5\n")
    cfg = load_config(path)
    assert cfg.tree.tick_rate_hz == 10.0 and isinstance(cfg.tree.tick_rate_hz, float)
    assert cfg.tree.retries.grasp == 5 and cfg.tree.retries.follow == 3
    assert cfg.servo == mission_servo_defaults()


def test_partial_servo_table_keeps_the_other_defaults(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text(
        "[servo.hand.gain]\ngain_at_zero = 0.8\n[servo.arm_raise.posture]\nRWristYaw = -0.4\n"
    )
    cfg = load_config(path)
    assert cfg.servo.hand.gain.gain_at_zero == 0.8
    assert cfg.servo.hand.gain.gain_at_infinity == TUNED_HAND_GAIN.gain_at_infinity
    assert cfg.servo.base.gain == TUNED_BASE_GAIN
    posture = cfg.servo.arm_raise.posture_dict
    assert posture["RWristYaw"] == -0.4 and posture["RElbowRoll"] == 0.767


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[tree]\ntick_hz = 3", "f.toml: config: unknown key 'tree.tick_hz' (known: "),
        (
            "[wrld]\nx = 1",
            "f.toml: config: unknown key 'wrld' (known: delivery, mission, servo, tree, world)",
        ),
        ("[world]\nx = 1", "f.toml: config: unknown key 'world.x' (known: box_x_range, "),
        ("[world]\nlight_range = [2, 1]", "world.light_range: need finite lower <= upper"),
        ("[world]\nperson_kinds = ['flying']", "world.person_kinds: unknown kind 'flying'"),
        ("[world]\ncalibration_scale = -1", "world.calibration_scale: must be >= 0"),
        ("[servo.hand]\nfoo = 1", "f.toml: config: [servo.hand] unknown keys ['foo']"),
        ("[servo.hand]\ndofs = 'legs'", "servo.hand.dofs: 'legs' is not one of"),
        ("[servo.hand.gain]\ngain_at_zero = -1", "adaptive gain: gains must be >= 0"),
        (
            '[tree.timeouts]\nbase_servo = "ten"',
            "f.toml: config: tree.timeouts.base_servo: expected a number, got 'ten' (str)",
        ),
        ("[tree]\ntick_rate_hz = -1", "f.toml: config: tree.tick_rate_hz: must be > 0, got -1.0"),
        ("[tree.retries]\ngrasp = 1.5", "tree.retries.grasp: expected an integer, got 1.5"),
        ("[tree.retries]\ngrasp = true", "tree.retries.grasp: expected an integer, got True"),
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
    cfg = with_overrides(Config(), {"tree.tick_rate_hz": 10, "servo.hand_stop.translation": 0.002})
    assert Config.from_dict(cfg.to_dict()) == cfg
    assert cfg.tree.tick_rate_hz == 10.0 and cfg.servo.hand_stop.translation == 0.002
    with pytest.raises(ConfigError, match=r"unknown key 'tree\.nope'"):
        with_overrides(Config(), {"tree.nope": 1})
