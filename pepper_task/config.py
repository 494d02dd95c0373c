"""Configuration: one TOML file into validated frozen dataclasses, one section per concern.

``load_config(path)`` reads the file with :mod:`tomllib` and builds a :class:`Config`; keys
that are absent keep their defaults (the thesis values where it gives them, see
``pepper_task/default.toml``, which equals the defaults). Bad input raises
:class:`~core.errors.ConfigError` with ONE line naming the key, e.g.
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
import enum
import math
import sys
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from core.errors import ConfigError
from servo.config import TUNED_BASE_GAIN, TUNED_HAND_GAIN, ServoConfig

if TYPE_CHECKING:
    from sim.world import WorldConfig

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
    if hint is ServoConfig:
        if not isinstance(value, Mapping):
            raise ConfigError(
                f"config: {path}: expected a table, got {value!r} ({_type_name(value)})"
            )
        merged = _deep_merge(_to_plain(mission_servo_defaults()), value)  # type: ignore[arg-type]
        try:
            return ServoConfig.from_mapping(merged)
        except ConfigError as exc:
            raise ConfigError(f"config: {exc}") from None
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
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, enum.Enum):
        return value.value
    if (
        isinstance(value, tuple)
        and value
        and all(isinstance(v, tuple) and len(v) == 2 and isinstance(v[0], str) for v in value)
    ):
        return {k: _to_plain(v) for k, v in value}  # (name, value) pairs: a table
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
    hand_servo: float = 40.0  # stage 4 (thesis: 17-33 s, tables 7.1 and 8.1)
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
    # Stage 6 vision grasp watch, off: while following, the head looks at the person and the
    # hand's roundels are out of the bottom camera's view (pepper-task run, seed 2: lost in
    # 109 of 123 follow ticks, not one box/hand pose pair compared), so it checks nothing and
    # the hand tracker's full threshold sweep on every frame slows the run.
    watch_grasp_while_delivering: bool = False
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
# servo: servo.config.ServoConfig, with the gains tuned in the MuJoCo world
# --------------------------------------------------------------------------------------------


def mission_servo_defaults() -> ServoConfig:
    """The mission's servo configuration: :class:`servo.config.ServoConfig` with the gains
    measured by ``pepper-task bench servo`` in the MuJoCo world (``TUNED_HAND_GAIN``,
    ``TUNED_BASE_GAIN``): the thesis's gains (sections 3.1 and 7.2) need 30 s and more for
    the arm (table 7.1) and ~150 s for the base from 0.5 m.
    """
    base = ServoConfig()
    return dataclasses.replace(
        base,
        hand=dataclasses.replace(base.hand, gain=TUNED_HAND_GAIN),
        base=dataclasses.replace(base.base, gain=TUNED_BASE_GAIN),
    )


def _deep_merge(base: Mapping[str, object], over: Mapping[str, object]) -> dict[str, object]:
    """``base`` with the keys of ``over`` replaced, tables merged recursively."""
    out: dict[str, object] = dict(base)
    for key, value in over.items():
        old = out.get(key)
        if isinstance(old, Mapping) and isinstance(value, Mapping):
            out[key] = _deep_merge(old, value)
        else:
            out[key] = value
    return out


# --------------------------------------------------------------------------------------------
# world: the seeded randomisation of an episode (sim.world.WorldConfig)
# --------------------------------------------------------------------------------------------

#: Person path kinds of the default randomisation: every scripted kind but "absent"
#: (sim/person.py SCENARIOS; "absent" is a failure-injection scenario).
DEFAULT_PERSON_KINDS: tuple[str, ...] = (
    "straight",
    "turning",
    "stopping",
    "leave_and_return",
    "static",
)


def _range_ok(value: tuple[float, float]) -> bool:
    return all(math.isfinite(v) for v in value) and value[0] <= value[1]


@dataclass(frozen=True)
class WorldSection(ConfigSection):
    """Randomisation of the episode, mapped onto :class:`sim.world.WorldConfig`.

    The box is drawn on the table (ranges relative to the table centre, as
    ``WorldConfig``); the robot's start pose is drawn RELATIVE to the box: its base centre
    ``d`` metres from the box centre, on the side of the table the robot comes from
    (``approach``: direction from the box to the robot, 0 = straight in front of the table,
    world -x), turned so that the box lies ``bearing`` off its heading (0 = straight ahead,
    positive = to the left). The thesis starts the base servo about 50 cm from the box
    (section 7.2). ``calibration_scale`` scales the controller's model error
    (:meth:`servo.kinematics.CalibrationError.sample`; 0 = exact model).
    """

    randomize: bool = True  # false: the nominal episode of sim.world.WorldConfig
    box_x_range: tuple[float, float] = (-0.35, -0.31)  # [m] box centre - table centre, x
    box_y_range: tuple[float, float] = (-0.25, 0.10)  # [m] idem, y
    box_yaw_range: tuple[float, float] = (-0.5, 0.5)  # [rad] box yaw
    robot_distance_range: tuple[float, float] = (0.4, 0.8)  # [m] base centre to box centre
    robot_approach_range_deg: tuple[float, float] = (-20.0, 20.0)  # [deg] box -> robot, from -x
    robot_bearing_range_deg: tuple[float, float] = (-30.0, 30.0)  # [deg] box off the heading
    light_range: tuple[float, float] = (0.5, 1.5)  # factor on the lights' diffuse colour
    person_kinds: tuple[str, ...] = DEFAULT_PERSON_KINDS  # one is drawn per seed
    person_start_time: float = 0.0  # [s] when the person starts walking
    person_gives_way: bool = True  # false: the person walks through the robot (sim.person)
    calibration_scale: float = 1.0  # CalibrationError.sample scale (1: ~1 deg, ~1 cm)

    def __post_init__(self) -> None:
        from sim.person import SCENARIOS

        for name in (
            "box_x_range",
            "box_y_range",
            "box_yaw_range",
            "robot_distance_range",
            "robot_approach_range_deg",
            "robot_bearing_range_deg",
            "light_range",
        ):
            value = getattr(self, name)
            require(_range_ok(value), name, f"need finite lower <= upper, got {list(value)}")
        require(self.robot_distance_range[0] > 0.0, "robot_distance_range", "must be > 0 m")
        require(self.light_range[0] > 0.0, "light_range", "light factors must be > 0")
        require(len(self.person_kinds) > 0, "person_kinds", "need at least one kind")
        for kind in self.person_kinds:
            require(
                kind in SCENARIOS,
                "person_kinds",
                f"unknown kind {kind!r} (known: {', '.join(SCENARIOS)})",
            )
        require(
            math.isfinite(self.person_start_time) and self.person_start_time >= 0.0,
            "person_start_time",
            f"must be >= 0 s, got {self.person_start_time}",
        )
        require(
            math.isfinite(self.calibration_scale) and self.calibration_scale >= 0.0,
            "calibration_scale",
            f"must be >= 0, got {self.calibration_scale}",
        )

    def person_kind(self, seed: int) -> str:
        """The person path kind of episode ``seed`` (seeded draw from ``person_kinds``)."""
        rng = np.random.default_rng([seed, 17])
        return str(self.person_kinds[int(rng.integers(len(self.person_kinds)))])

    def world_config(self, seed: int, **overrides: object) -> WorldConfig:
        """The :class:`sim.world.WorldConfig` of episode ``seed`` (box, light, person, and
        the robot's start pose relative to the box where ``WorldConfig`` draws it; else
        :meth:`robot_start` places the robot once the box is placed,
        :func:`pepper_task.run_cmd.make_world`)."""
        from sim.person import YieldConfig
        from sim.world import WorldConfig

        kwargs: dict[str, Any] = {
            "seed": seed,
            "randomize": self.randomize,
            "box_x_range": self.box_x_range,
            "box_y_range": self.box_y_range,
            "box_yaw_range": self.box_yaw_range,
            "light_range": self.light_range,
            "person": self.person_kind(seed),
            "person_start_time": self.person_start_time,
            "person_yield": YieldConfig(enabled=self.person_gives_way),
        }
        known = {f.name for f in dataclasses.fields(WorldConfig)}
        if "robot_placement" in known:  # the world draws the start pose relative to the box
            lo, hi = self.robot_bearing_range_deg
            kwargs.update(
                robot_placement="relative",
                robot_distance_range=self.robot_distance_range,
                robot_bearing_range=tuple(math.radians(v) for v in self.robot_approach_range_deg),
                # WorldConfig: yaw = line of sight + heading, so the box is -heading off it
                robot_heading_range=(math.radians(-hi), math.radians(-lo)),
            )
        kwargs.update(overrides)
        return WorldConfig(**{k: v for k, v in kwargs.items() if k in known})

    def robot_start(self, seed: int, box_xyyaw: tuple[float, float, float]) -> dict[str, float]:
        r"""Base joints (base_x [m], base_y [m], base_yaw [rad]) of the start pose.

        .. math:: p_r = p_o - d\,(\cos a, \sin a),\quad
                  \psi_r = \operatorname{atan2}(p_o - p_r) - \beta

        with ``d``, ``a`` (approach) and ``beta`` (bearing) drawn uniformly.
        """
        rng = np.random.default_rng([seed, 13])
        d = float(rng.uniform(*self.robot_distance_range))
        a = math.radians(float(rng.uniform(*self.robot_approach_range_deg)))
        beta = math.radians(float(rng.uniform(*self.robot_bearing_range_deg)))
        if not self.randomize:
            d = 0.5 * sum(self.robot_distance_range)
            a = math.radians(0.5 * sum(self.robot_approach_range_deg))
            beta = math.radians(0.5 * sum(self.robot_bearing_range_deg))
        bx, by, _ = box_xyyaw
        x, y = bx - d * math.cos(a), by - d * math.sin(a)
        yaw = math.atan2(by - y, bx - x) - beta
        return {"base_x": x, "base_y": y, "base_yaw": (yaw + math.pi) % (2 * math.pi) - math.pi}


# --------------------------------------------------------------------------------------------
# delivery (stage 6)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DeliverySection(ConfigSection):
    """Stage 6 of the mission: the settings of :class:`pepper_task.delivery.DeliveryConfig`
    a run may change (the follow servo keeps thesis A.5's Z* = 1.2 m)."""

    handover_distance_m: float = 0.75  # [m] base to person for the hand-over (arm ~0.45 m)
    coast_s: float = 1.5  # [s] a person missed this long still counts as "visible"
    gaze_max_yaw: float = 0.7  # [rad] |HeadYaw| while looking at the person
    search_wz_rps: float = 0.4  # [rad/s] turn in place while nobody is seen
    search_turns: float = 2.0  # full turns before the person search is exhausted

    def __post_init__(self) -> None:
        for name in ("handover_distance_m", "search_wz_rps", "search_turns"):
            value = getattr(self, name)
            require(_positive(value), name, f"must be > 0, got {value}")
        require(
            math.isfinite(self.coast_s) and self.coast_s >= 0.0,
            "coast_s",
            f"must be >= 0 s, got {self.coast_s}",
        )
        require(
            math.isfinite(self.gaze_max_yaw) and 0.0 <= self.gaze_max_yaw <= 2.0,
            "gaze_max_yaw",
            f"must be in [0, 2] rad, got {self.gaze_max_yaw}",
        )

    def delivery_config(self) -> Any:
        """The :class:`pepper_task.delivery.DeliveryConfig` of these settings."""
        from pepper_task.delivery import DeliveryConfig

        try:
            return DeliveryConfig(
                handover_distance_m=self.handover_distance_m,
                coast_s=self.coast_s,
                gaze_max_yaw=self.gaze_max_yaw,
                search_wz_rps=self.search_wz_rps,
                search_turns=self.search_turns,
            )
        except ConfigError as exc:
            raise ConfigError(f"config: {exc}") from None


# --------------------------------------------------------------------------------------------
# the file
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Config(ConfigSection):
    """The whole configuration file."""

    mission: MissionConfig = field(default_factory=MissionConfig)
    tree: TreeConfig = field(default_factory=TreeConfig)
    servo: ServoConfig = field(default_factory=mission_servo_defaults)
    world: WorldSection = field(default_factory=WorldSection)
    delivery: DeliverySection = field(default_factory=DeliverySection)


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
