"""Configuration: one TOML file into validated frozen dataclasses, one section per concern.

``load_config(path)`` reads the file with :mod:`tomllib` and builds a :class:`Config`; keys
that are absent keep their defaults (``pepper_task/default.toml`` spells every one out and
equals them). The sections are the packages' own plain frozen dataclasses, validated in their
``__post_init__``, with no converter of their own:

- ``[mission]``: :class:`MissionConfig`, the seed and time limit of the run;
- ``[tree]``: :class:`trees.config.TreeConfig`, tick rate, stage timeouts and retries;
- ``[servo]``: :class:`servo.config.ServoConfig`, the laws, with the gains the mission
  runs; ``preset = "thesis"`` starts from the thesis's gains instead
  (:data:`servo.config.SERVO_PRESETS`);
- ``[motions]``: :class:`servo.motion_config.MotionsConfig`, the open-loop moves between the
  servo stages (lift, back-off, step back, box search, hand-over postures) and the grasp;
- ``[world]``: :class:`WorldSection`, the episode's seeded randomisation;
- ``[delivery]``: :class:`DeliverySection`, stage 6.

ONE loader, :func:`load_section`, turns a TOML table into any frozen dataclass by its type
hints (float, int, bool, str, tuples, ``((name, value), ...)`` and ``dict[str, ...]`` from
tables keyed by joint name, Enums, nested dataclasses). A table changes only the keys it
names: the others keep the values of the section it is merged onto (the field's default in
its parent, or the named preset); a table keyed by joint name (a posture) likewise changes
only the joints it names. Bad input raises :class:`~core.errors.ConfigError` with ONE
line naming the full key path, e.g.
``config: tree.timeouts.base_servo: expected a number, got 'ten' (str)``,
``config: unknown key 'tree.tick_hz' (known: camera_timeout, ...)``, and a section's own
``__post_init__`` check ``gain_at_zero: must be finite and >= 0, got -1.0`` comes out as
``config: servo.hand.gain.gain_at_zero: must be finite and >= 0, got -1.0``.

Adding a section: a frozen dataclass of typed fields validated with
:func:`core.errors.require` (naming the field), added as a field of :class:`Config` and to
``default.toml`` with a comment.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import sys
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from core.errors import ConfigError, require
from servo.config import ServoConfig, servo_preset
from servo.handover import DeliveryConfig
from servo.motion_config import MotionsConfig
from servo.safety import SafetyConfig
from sim.realism import PRESETS as REALISM_PRESETS
from sim.realism import RealismProfile
from trees.config import TreeConfig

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

T = TypeVar("T")

#: Sections that accept a ``preset = "<name>"`` key: the named instance the table's other
#: keys are merged onto (``[servo] preset = "thesis"``).
PRESETS: Mapping[type, Callable[[str], object]] = {
    ServoConfig: servo_preset,
    RealismProfile: RealismProfile.named,
}

# --------------------------------------------------------------------------------------------
# the loader: TOML table -> frozen dataclass, by type hints
# --------------------------------------------------------------------------------------------


def _shown(value: object) -> str:
    return f"{value!r} ({type(value).__name__})"


def _error(path: str, message: str) -> ConfigError:
    return ConfigError(f"config: {path}: {message}")


def _checked(make: Callable[[], T], path: str) -> T:
    """``make()``, its ConfigError (from a ``__post_init__``) prefixed with ``path``."""
    try:
        return make()
    except (ValueError, TypeError) as exc:  # ConfigError is a ValueError
        raise ConfigError(f"config: {path}.{exc}" if path else f"config: {exc}") from None


def load_section(cls: type[T], data: object, path: str = "", base: T | None = None) -> T:
    """The dataclass ``cls`` from the TOML table ``data`` (at dotted ``path`` in the file).

    Keys absent from ``data`` keep their value in ``base`` (default: ``cls()``; a
    ``preset`` key, where :data:`PRESETS` allows one, names another). Unknown keys, wrong
    types and the dataclass's own checks raise ConfigError naming the key path.
    """
    if not isinstance(data, Mapping):
        raise _error(path, f"expected a table, got {_shown(data)}")
    table = dict(data)
    make_preset = PRESETS.get(cls)
    known = sorted([f.name for f in dataclasses.fields(cls)] + (["preset"] if make_preset else []))
    prefix = f"{path}." if path else ""
    for key in table:
        if key not in known:
            raise ConfigError(f"config: unknown key '{prefix}{key}' (known: {', '.join(known)})")
    if make_preset is not None and "preset" in table:
        name = table.pop("preset")
        if not isinstance(name, str):
            raise _error(f"{prefix}preset", f"expected a string, got {_shown(name)}")
        base = _checked(lambda: make_preset(name), path)
    start: Any = base if base is not None else _checked(cls, path)
    hints = typing.get_type_hints(cls)
    kwargs = {
        key: _convert(value, hints[key], f"{prefix}{key}", getattr(start, key))
        for key, value in table.items()
    }
    return _checked(lambda: dataclasses.replace(start, **kwargs), path)


#: Scalar field types: (accepted TOML types, what the message says is expected).
_SCALARS: dict[type, tuple[tuple[type, ...], str]] = {
    bool: ((bool,), "true or false"),
    int: ((int,), "an integer"),
    float: ((int, float), "a number"),
    str: ((str,), "a string"),
}


def _pair_value_type(hint: Any) -> Any | None:
    """``X`` when ``hint`` is ``tuple[tuple[str, X], ...]`` (a table keyed by name), else None."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) is not tuple or len(args) != 2 or args[1] is not Ellipsis:
        return None
    inner = typing.get_args(args[0])
    if typing.get_origin(args[0]) is tuple and len(inner) == 2 and inner[0] is str:
        return inner[1]
    return None


def _item_types(hint: Any, n: int, path: str) -> list[Any]:
    """Element types of a ``tuple[...]`` hint for ``n`` values (homogeneous or fixed)."""
    args = typing.get_args(hint)
    if len(args) == 2 and args[1] is Ellipsis:
        return [args[0]] * n
    if n != len(args):
        raise _error(path, f"expected {len(args)} values, got {n}")
    return list(args)


def _convert(value: object, hint: Any, path: str, current: object = None) -> object:
    """Check ``value`` against the type ``hint`` and convert it (int -> float, list -> tuple,
    table -> dataclass merged onto ``current``)."""
    if dataclasses.is_dataclass(hint):
        return load_section(hint, value, path, current if isinstance(current, hint) else None)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        options = [m.value for m in hint]
        if isinstance(value, bool) or value not in options:
            shown = ", ".join(repr(o) for o in options)
            raise _error(path, f"expected one of {shown}, got {_shown(value)}")
        return hint(value)
    if hint in _SCALARS:
        accepted, expected = _SCALARS[hint]
        if not isinstance(value, accepted) or (hint is not bool and isinstance(value, bool)):
            raise _error(path, f"expected {expected}, got {_shown(value)}")
        return float(value) if hint is float else value
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(options) == 1:  # X | None: TOML has no null, the value is an X
            return _convert(value, options[0], path, current)
    elif origin is tuple and _pair_value_type(hint) is not None:
        merged = _convert_named(value, _pair_value_type(hint), path, dict(current or ()))
        return tuple(merged.items())
    elif origin is tuple:
        return _convert_tuple(value, hint, path)
    elif origin in (dict, Mapping):
        return _convert_named(value, typing.get_args(hint)[1], path, dict(current or {}))
    raise _error(path, f"unsupported field type {hint!r}")


def _convert_named(
    value: object, value_type: Any, path: str, current: dict[str, object]
) -> dict[str, object]:
    """A table keyed by name (e.g. a posture by joint name) merged onto ``current``: the
    names it gives are set (in the order of ``current``, new names last), the others kept."""
    if not isinstance(value, Mapping):
        raise _error(path, f"expected a table keyed by name, got {_shown(value)}")
    return {**current, **{str(k): _convert(v, value_type, f"{path}.{k}") for k, v in value.items()}}


def _convert_tuple(value: object, hint: Any, path: str) -> tuple[object, ...]:
    if not isinstance(value, (list, tuple)):
        raise _error(path, f"expected an array, got {_shown(value)}")
    item_types = _item_types(hint, len(value), path)
    return tuple(_convert(v, t, f"{path}[{i}]") for i, (v, t) in enumerate(zip(value, item_types)))


def to_plain(section: object) -> dict[str, object]:
    """The dataclass ``section`` as plain TOML-able data that :func:`load_section` turns back
    into it (tables, arrays, numbers, strings, booleans)."""
    hints = typing.get_type_hints(type(section))
    return {
        f.name: _plain(getattr(section, f.name), hints[f.name]) for f in dataclasses.fields(section)
    }


def _plain(value: object, hint: Any) -> object:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_plain(value)
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, tuple):
        pair_type = _pair_value_type(hint)
        if pair_type is not None:
            return {k: _plain(v, pair_type) for k, v in value}
        args = typing.get_args(hint)
        item_types = [args[0]] * len(value) if args[-1:] == (Ellipsis,) else list(args)
        return [_plain(v, t) for v, t in zip(value, item_types or [Any] * len(value))]
    if isinstance(value, Mapping):
        value_type = (typing.get_args(hint) or (Any, Any))[1]
        return {str(k): _plain(v, value_type) for k, v in value.items()}
    return value


class PlainData:
    """Mixin of the app's sections: :meth:`to_dict` (plain data, e.g. for a report)."""

    def to_dict(self) -> dict[str, object]:
        """Plain dict (tables, arrays, numbers) that :func:`load_section` turns back into self."""
        return to_plain(self)


def _positive(value: float) -> bool:
    return math.isfinite(value) and value > 0.0


# --------------------------------------------------------------------------------------------
# mission
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MissionConfig(PlainData):
    """The whole run."""

    seed: int = 0  # seed of the numpy Generator of the run
    max_time: float = 600.0  # [s] sim time; the run is aborted after this

    def __post_init__(self) -> None:
        require(self.seed >= 0, "seed", f"must be >= 0, got {self.seed}")
        require(_positive(self.max_time), "max_time", f"must be > 0, got {self.max_time}")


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
class WorldSection(PlainData):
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
    # the hand plate's markers (sim.hand_plate): the thesis's roundels, or a QR / ArUco code
    hand_markers: str = "roundels"
    # the realism profile (sim/realism.py): "pepper" (Pepper's sensors, actuators and
    # physics: the default since issue #14) or "ideal" (exact data: for tests that need it);
    # a [realism] table overrides single figures of it
    realism: str = "pepper"
    # render a camera that is being read on a worker thread as it is exposed (the same
    # pixels, overlapped with the physics: sim/render_ahead.py); false: on the first read
    render_ahead: bool = True

    def __post_init__(self) -> None:
        from sim.hand_plate import HAND_MARKERS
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
        require(
            self.realism in REALISM_PRESETS,
            "realism",
            f"must be one of {', '.join(REALISM_PRESETS)}, got {self.realism!r}",
        )
        require(
            self.hand_markers in HAND_MARKERS,
            "hand_markers",
            f"must be one of {', '.join(HAND_MARKERS)}, got {self.hand_markers!r}",
        )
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
        :func:`pepper_task.mission.make_world`)."""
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
            "hand_markers": self.hand_markers,
            "render_ahead": self.render_ahead,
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


#: Defaults of the stage-6 settings: :class:`servo.handover.DeliveryConfig`'s own, written
#: there once.
_DELIVERY = DeliveryConfig()


@dataclass(frozen=True)
class DeliverySection(PlainData):
    """Stage 6 of the mission: the settings of :class:`servo.handover.DeliveryConfig` a run
    may change (the follow servo keeps thesis A.5's Z* = 1.2 m), with its defaults."""

    handover_distance_m: float = _DELIVERY.handover_distance_m  # [m] base to person, hand-over
    coast_s: float = _DELIVERY.coast_s  # [s] a person missed this long still counts as "visible"
    gaze_max_yaw: float = _DELIVERY.gaze_max_yaw  # [rad] |HeadYaw| while looking at the person
    search_wz_rps: float = _DELIVERY.search_wz_rps  # [rad/s] turn in place while nobody is seen
    search_turns: float = _DELIVERY.search_turns  # full turns before the person search ends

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

    def delivery_config(self) -> DeliveryConfig:
        """The :class:`servo.handover.DeliveryConfig` of these settings."""
        try:
            return dataclasses.replace(
                _DELIVERY,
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
class Config(PlainData):
    """The whole configuration file."""

    mission: MissionConfig = field(default_factory=MissionConfig)
    tree: TreeConfig = field(default_factory=TreeConfig)
    servo: ServoConfig = field(default_factory=ServoConfig)
    motions: MotionsConfig = field(default_factory=MotionsConfig)
    world: WorldSection = field(default_factory=WorldSection)
    delivery: DeliverySection = field(default_factory=DeliverySection)
    # the base's safety layer on the sonars and bumpers (servo/safety.py)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    # the effective realism profile: the preset [world] realism names, with the [realism]
    # table's overrides (sim/realism.py names each figure's source)
    realism: RealismProfile = field(default_factory=RealismProfile.pepper)

    def __post_init__(self) -> None:
        require(
            self.realism.name == self.world.realism,
            "realism",
            f"profile {self.realism.name!r} differs from world.realism {self.world.realism!r}",
        )

    def to_dict(self) -> dict[str, object]:
        """Plain data; ``realism`` holds only the figures that differ from the preset
        ``world.realism`` names (omitted when none do), so the file stays what was written."""
        out = to_plain(self)
        preset = RealismProfile.named(self.world.realism).to_dict()
        diff = {k: v for k, v in self.realism.to_dict().items() if preset.get(k) != v}
        if diff:
            out["realism"] = diff
        else:
            out.pop("realism", None)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> Config:
        """Build from a parsed TOML document (see :func:`load_section`); the ``[realism]``
        table starts from the preset that ``[world] realism`` names."""
        doc = dict(data)
        world = doc.get("world")
        default = WorldSection().realism
        name = world.get("realism", default) if isinstance(world, Mapping) else default
        table = doc.get("realism", {})
        if isinstance(table, Mapping) and isinstance(name, str) and "preset" not in table:
            doc["realism"] = {"preset": name, **{k: v for k, v in table.items() if k != "name"}}
        return load_section(cls, doc)


def ideal_config(config: Config | None = None) -> Config:
    """``config`` (default: the defaults) with the "ideal" realism profile: exact sensors,
    actuators and physics, for the tests that need exact data (seeded timelines)."""
    return with_overrides(config if config is not None else Config(), {"world.realism": "ideal"})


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
        shown = str(path) if str(path).isprintable() else repr(str(path))  # one line
        raise ConfigError(f"cannot read config file {shown}: {exc.strerror}") from None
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
