"""Configuration: one TOML file into validated frozen dataclasses, one section per concern.

``load_config(path)`` reads the file with :mod:`tomllib` and builds a :class:`Config`; keys
that are absent keep their defaults (the thesis values where it gives them, see
``pepper_task/default.toml``, which equals the defaults). Bad input raises
:class:`~pepper_task.errors.ConfigError` with ONE line naming the key, e.g.
``config: tree.timeouts.base_servo: expected a number, got 'ten' (str)`` or
``config: unknown key 'tree.tick_hz' (known: camera_timeout, ...)``.

Adding a section for another concern: subclass :class:`ConfigSection` with a frozen
dataclass of typed fields (float, int, bool, str, tuple[float, ...], dict[str, float] for
per-joint settings keyed by joint name, or a nested section), validate in
``__post_init__`` with :func:`require`, and add it as a field of :class:`Config`.
:meth:`ConfigSection.from_dict` then rejects unknown keys and wrong types for it too.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from pepper_task.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - the project's venv is 3.11+
    try:
        import tomli as tomllib
    except ModuleNotFoundError:
        tomllib = None

DEFAULT_TOML = Path(__file__).with_name("default.toml")

S = TypeVar("S", bound="ConfigSection")


def require(condition: bool, key: str, message: str) -> None:
    """Raise :class:`ConfigError` ``"<key>: <message>"`` unless ``condition`` holds."""
    if not condition:
        raise ConfigError(f"{key}: {message}")


def _type_name(value: object) -> str:
    return type(value).__name__


def _convert(value: object, hint: Any, path: str) -> object:
    """Check ``value`` against the type ``hint`` and convert it (int -> float, list -> tuple)."""
    origin = typing.get_origin(hint)
    if isinstance(hint, type) and issubclass(hint, ConfigSection):
        if not isinstance(value, Mapping):
            raise ConfigError(
                f"config: {path}: expected a table, got {value!r} ({_type_name(value)})"
            )
        return hint.from_dict(value, path)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(
                f"config: {path}: expected true or false, got {value!r} ({_type_name(value)})"
            )
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(
                f"config: {path}: expected an integer, got {value!r} ({_type_name(value)})"
            )
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(
                f"config: {path}: expected a number, got {value!r} ({_type_name(value)})"
            )
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(
                f"config: {path}: expected a string, got {value!r} ({_type_name(value)})"
            )
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(
                f"config: {path}: expected an array, got {value!r} ({_type_name(value)})"
            )
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"config: {path}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin in (dict, Mapping):
        _key_type, value_type = typing.get_args(hint)
        if not isinstance(value, Mapping):
            raise ConfigError(
                f"config: {path}: expected a table, got {value!r} ({_type_name(value)})"
            )
        return {str(k): _convert(v, value_type, f"{path}.{k}") for k, v in value.items()}
    raise ConfigError(f"config: {path}: unsupported field type {hint!r}")


def _to_plain(value: object) -> object:
    if isinstance(value, ConfigSection):
        return value.to_dict()
    if isinstance(value, tuple):
        return [_to_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _to_plain(v) for k, v in value.items()}
    return value


class ConfigSection:
    """Mixin of the configuration dataclasses: strict construction from a TOML table."""

    @classmethod
    def from_dict(cls: type[S], data: Mapping[str, object], path: str = "") -> S:
        """Build the section from ``data``; unknown keys and wrong types raise ConfigError.

        ``path`` is the dotted name of this section in the file (for the messages).
        """
        hints = typing.get_type_hints(cls)
        names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        prefix = f"{path}." if path else ""
        for key in data:
            if key not in names:
                raise ConfigError(
                    f"config: unknown key '{prefix}{key}' (known: {', '.join(sorted(names))})"
                )
        kwargs = {key: _convert(value, hints[key], f"{prefix}{key}") for key, value in data.items()}
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            raise ConfigError(f"config: {prefix}{exc}") from None

    def to_dict(self) -> dict[str, object]:
        """Plain dict (tables, arrays, numbers) that :meth:`from_dict` turns back into self."""
        return {
            f.name: _to_plain(getattr(self, f.name))
            for f in dataclasses.fields(self)  # type: ignore[arg-type]
        }


def _positive(value: float) -> bool:
    return math.isfinite(value) and value > 0.0


# --------------------------------------------------------------------------------------------
# mission
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MissionConfig(ConfigSection):
    """The whole run."""

    seed: int = 0  # seed of the numpy Generator of the run
    max_time: float = 600.0  # [s] sim time; the run is aborted after this

    def __post_init__(self) -> None:
        require(self.seed >= 0, "seed", f"must be >= 0, got {self.seed}")
        require(_positive(self.max_time), "max_time", f"must be > 0, got {self.max_time}")


# --------------------------------------------------------------------------------------------
# tree
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StageTimeouts(ConfigSection):
    """Simulation-time budget of each stage [s] (includes the stage's own recoveries).

    The thesis measures 27 s for the base servo from 50 cm (section 7.2) and 17 to 30 s
    for the arm servo (table 7.1); the budgets leave about twice that.
    """

    init_tracker: float = 60.0  # stage 1: find the box, initialise the tracker
    base_servo: float = 90.0  # stage 2 (thesis: 27 s from 50 cm, section 7.2)
    raise_arm: float = 20.0  # stage 3: open-loop arm raise
    hand_servo: float = 90.0  # stage 4 (thesis: 17-30 s, table 7.1)
    close_and_lift: float = 20.0  # stage 5
    deliver: float = 180.0  # stage 6: find and follow the person, hand over
    reinit_tracker: float = 10.0  # re-initialising the box tracker inside stage 4

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            require(_positive(value), f.name, f"must be > 0 s, got {value}")


@dataclass(frozen=True)
class StageRetries(ConfigSection):
    """Bounded recoveries: how many times a stage may recover and try again."""

    base_servo: int = 3  # box lost during the base servo: stop, re-initialise, resume
    hand_servo: int = 3  # box or markers lost during the hand servo
    grasp: int = 2  # grasp failed or box dropped: open, back off, servo again
    follow: int = 3  # person lost: search again

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            require(value >= 0, f.name, f"must be >= 0, got {value}")


@dataclass(frozen=True)
class TreeConfig(ConfigSection):
    """The behaviour tree: tick rate, stage timeouts, retries."""

    tick_rate_hz: float = 20.0  # thesis 7.2: "each iteration is done at 20Hz"
    camera_timeout: float = 1.0  # [s] a tracker whose newest frame is older fails
    hand_settle_time: float = 1.0  # [s] wait after an open/close command (no tactile feedback)
    watch_grasp_while_delivering: bool = True  # keep checking that the box moves with the hand
    timeouts: StageTimeouts = field(default_factory=StageTimeouts)
    retries: StageRetries = field(default_factory=StageRetries)

    def __post_init__(self) -> None:
        require(
            _positive(self.tick_rate_hz), "tick_rate_hz", f"must be > 0, got {self.tick_rate_hz}"
        )
        require(
            _positive(self.camera_timeout),
            "camera_timeout",
            f"must be > 0 s, got {self.camera_timeout}",
        )
        require(
            math.isfinite(self.hand_settle_time) and self.hand_settle_time >= 0.0,
            "hand_settle_time",
            f"must be >= 0 s, got {self.hand_settle_time}",
        )

    @property
    def tick_period(self) -> float:
        """Period of one tick [s]."""
        return 1.0 / self.tick_rate_hz


# --------------------------------------------------------------------------------------------
# servo
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AdaptiveGain(ConfigSection):
    """ViSP's adaptive gain (thesis eq. 3.5).

    .. math:: \\lambda(\\|e\\|) = (\\lambda_0 - \\lambda_\\infty)
              e^{-\\lambda'_0 \\|e\\| / (\\lambda_0 - \\lambda_\\infty)} + \\lambda_\\infty

    Defaults: the final 6-DOF servo, lambda_0 = 0.02, lambda_inf = 0.07, lambda'_0 = 3
    (sections 3.1 and 8.1).
    """

    lambda_0: float = 0.02  # gain at ||e|| = 0
    lambda_inf: float = 0.07  # gain as ||e|| -> infinity
    lambda_slope: float = 3.0  # lambda'_0, slope at ||e|| = 0

    def __post_init__(self) -> None:
        for name in ("lambda_0", "lambda_inf", "lambda_slope"):
            value = getattr(self, name)
            require(_positive(value), name, f"must be > 0, got {value}")


def _base_gain() -> AdaptiveGain:
    # thesis 7.2: lambda_0 = 0.02, lambda_inf = 0.03, lambda'_0 = 3 "for the base task"
    return AdaptiveGain(lambda_0=0.02, lambda_inf=0.03, lambda_slope=3.0)


@dataclass(frozen=True)
class ServoTaskConfig(ConfigSection):
    """One PBVS task: its gain and its stop thresholds."""

    gain: AdaptiveGain = field(default_factory=AdaptiveGain)
    stop_translation: float = 0.001  # [m] thesis table 7.1: 1 mm
    stop_rotation_deg: float = 1.0  # [deg] thesis table 7.1: 1 deg

    def __post_init__(self) -> None:
        require(
            _positive(self.stop_translation),
            "stop_translation",
            f"must be > 0 m, got {self.stop_translation}",
        )
        require(
            _positive(self.stop_rotation_deg),
            "stop_rotation_deg",
            f"must be > 0 deg, got {self.stop_rotation_deg}",
        )

    @property
    def stop_rotation(self) -> float:
        """Rotation stop threshold [rad]."""
        return math.radians(self.stop_rotation_deg)


def _base_task() -> ServoTaskConfig:
    # The thesis gives no stop thresholds for the base servo: 1 cm / 2 deg is enough for the
    # box to be in reach of the arm (its hand servo then corrects to 1 mm / 1 deg).
    return ServoTaskConfig(gain=_base_gain(), stop_translation=0.01, stop_rotation_deg=2.0)


@dataclass(frozen=True)
class ServoConfig(ConfigSection):
    """The two PBVS tasks: the base (stage 2) and the hand (stage 4)."""

    base: ServoTaskConfig = field(default_factory=_base_task)
    hand: ServoTaskConfig = field(default_factory=ServoTaskConfig)


# --------------------------------------------------------------------------------------------
# the file
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Config(ConfigSection):
    """The whole configuration file."""

    mission: MissionConfig = field(default_factory=MissionConfig)
    tree: TreeConfig = field(default_factory=TreeConfig)
    servo: ServoConfig = field(default_factory=ServoConfig)


def parse_config(text: str, source: str = "<string>") -> Config:
    """Build a :class:`Config` from TOML text."""
    if tomllib is None:  # pragma: no cover
        raise ConfigError("reading TOML needs Python 3.11+ (tomllib) or the tomli package")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML: {exc}") from None
    try:
        return Config.from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_config(path: str | Path | None = None) -> Config:
    """Load a TOML file (None: the defaults, which equal ``pepper_task/default.toml``)."""
    if path is None:
        return Config()
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path}: {exc.strerror}") from None
    return parse_config(text, str(path))


def with_overrides(config: Config, overrides: Mapping[str, object]) -> Config:
    """A copy of ``config`` with dotted keys replaced, e.g. ``{"tree.tick_rate_hz": 10}``."""
    data: dict[str, Any] = config.to_dict()
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node = data
        for i, part in enumerate(parts[:-1]):
            if not isinstance(node.get(part), dict):
                raise ConfigError(f"config: unknown key '{'.'.join(parts[: i + 1])}'")
            node = node[part]
        if parts[-1] not in node:
            raise ConfigError(f"config: unknown key '{dotted}'")
        node[parts[-1]] = value
    return Config.from_dict(data)
