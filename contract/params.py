"""Each steering geometry's joints and parameters as data: the one place for them.

A parameter's name, unit, whether it is an angle (radians in code, ``_deg`` in robot files,
degrees for people), whether it must be positive, its default (None: required), a default
search-box half-width, and the manoeuvre that makes it observable. The robot file, the
engine's models, the summary, the simulator and the benchmarks all look parameters up here.
Adding a model: its kinematics module in ``calib/models/`` and one ``ModelParams`` entry here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any


@dataclass(frozen=True)
class ParameterInfo:
    """One estimated quantity of a model (SI units; angles in rad)."""

    name: str
    unit: str = "m"  # SI unit of the value in code: m, rad, s, or "" (unitless)
    positive: bool = False
    default: float | None = None  # None: required in [initial]
    bound: float = 0.0  # a typical search-box half-width (SI), for plans and docs
    hint: str = "drive more varied motion"  # what to drive when it is unobservable

    @property
    def angle(self) -> bool:
        return self.unit == "rad"

    def human(self) -> tuple[float, str]:
        """Factor and unit that show the value to a person: deg, ms, mm, or unitless."""
        return {
            "rad": (math.degrees(1.0), "deg"),
            "s": (1e3, "ms"),
            "m": (1e3, "mm"),
        }.get(self.unit, (1.0, ""))


SPIRAL_PAIR = "the calibration spiral pair: inwards one way, then at once outwards the other way"


@dataclass(frozen=True)
class Manoeuvre:
    """What a model must drive for all its parameters to be observable, as data:
    ``selfcal manoeuvre`` plans it, the detector and the observability report name it."""

    description: str = SPIRAL_PAIR
    # Sideways sway during the spirals (holonomic robots): peak lateral speed as a share of
    # the forward speed, one period every ``sway_period`` m of travel; 0 = none.
    sway: float = 0.0
    sway_period: float = 2.0
    # The spiral pair driven forwards, then once more in reverse (a model whose parameters
    # differ with the direction of travel); the detector joins the two into one window.
    reverse: bool = False


@dataclass(frozen=True)
class ModelParams:
    """A steering geometry's joint roles (robot-file ``[joints]`` keys) and parameters."""

    name: str
    joint_roles: tuple[str, ...]
    parameters: tuple[ParameterInfo, ...]
    manoeuvre: Manoeuvre = Manoeuvre()
    lateral: bool = False  # the robot can move sideways (its body velocity has a y part)
    # The robot file's [lasers] names: each its own pose and clock offset, named
    # ``<laser>.laser_x`` ...; empty: one laser, its keys ``laser_x`` ... (as ever).
    lasers: tuple[str, ...] = ()

    def all_parameters(self) -> tuple[ParameterInfo, ...]:
        """The model's own parameters, then the laser pose and clock offset every model has
        (one set per laser when the robot file has [lasers])."""
        if not self.lasers:
            return self.parameters + COMMON_PARAMETERS
        return self.parameters + tuple(p for n in self.lasers for p in laser_parameters(n))

    def with_lasers(self, names: tuple[str, ...]) -> ModelParams:
        """The same model with one pose and clock offset per laser in ``names``."""
        return replace(self, lasers=tuple(names))


_TURN_BOTH_WAYS = "turn both ways: the laser's lever arm shows only in rotation"

# The laser's pose on the robot and the clock offset: every model estimates these.
COMMON_PARAMETERS = (
    ParameterInfo("laser_x", bound=0.02, hint=_TURN_BOTH_WAYS),
    ParameterInfo("laser_y", bound=0.02, hint=_TURN_BOTH_WAYS),
    ParameterInfo("laser_yaw", unit="rad", bound=math.radians(2.5),
                  hint="drive straight stretches and turns"),
    ParameterInfo("time_offset", unit="s", default=0.0, bound=0.05,
                  hint="change speed and turn rate (start, stop, reverse the spiral)"),
)



def laser_parameters(laser: str) -> tuple[ParameterInfo, ...]:
    """The pose and clock offset of laser ``laser``: ``<laser>.laser_x`` ..."""
    return tuple(replace(p, name=f"{laser}.{p.name}") for p in COMMON_PARAMETERS)


def base_name(name: str) -> str:
    """A parameter's name without its laser: ``front.laser_yaw`` -> ``laser_yaw``."""
    return name.rpartition(".")[2]


def laser_of(name: str) -> str | None:
    """The laser a parameter belongs to (``front.laser_x`` -> ``front``), else None."""
    head, dot, _ = name.rpartition(".")
    return head if dot else None


_SPIRAL = "turn: drive curves of several radii (the calibration spiral)"
_WHEEL_DIAMETER = ParameterInfo("wheel_diameter", positive=True, bound=0.01,
                                hint="drive a longer distance")
_WHEELBASE = ParameterInfo("wheelbase", positive=True, bound=0.025, hint=_SPIRAL)
_STEERING_OFFSET = ParameterInfo("steering_offset", unit="rad", bound=math.radians(2.5),
                                 hint="drive straight and curved, turning both ways")
_STEERING_SCALE = ParameterInfo(
    "steering_scale", unit="", positive=True, default=1.0, bound=0.05,
    hint="turn with a wide range of steering angles, both ways",
)
# The two sides' wheel radii (differential, skid-steer).
_WHEEL_RADII = tuple(
    ParameterInfo(f"wheel_radius_{side}", positive=True, bound=0.005,
                  hint="drive a longer distance, with turns both ways")
    for side in ("left", "right")
)

TRICYCLE = ModelParams(
    "tricycle",
    ("wheel", "steering"),
    (_WHEEL_DIAMETER, _WHEELBASE, _STEERING_OFFSET, _STEERING_SCALE),
)

DIFFERENTIAL = ModelParams(
    "differential",
    ("left", "right"),
    (*_WHEEL_RADII, ParameterInfo("wheel_separation", positive=True, bound=0.02, hint=_SPIRAL)),
)

# Car-like: driven rear axle, steered front axle as one virtual (bicycle) steering angle;
# origin mid rear axle. ``wheel`` is the rear wheel's rotation (one encoder).
ACKERMANN = ModelParams(
    "ackermann",
    ("wheel", "steering"),
    (_WHEEL_DIAMETER, _WHEELBASE, _STEERING_OFFSET, _STEERING_SCALE),
)

# The same car with an encoder on each rear wheel: the axle's travel is their mean.
ACKERMANN_DUAL = ModelParams(
    "ackermann_dual", ("rear_left", "rear_right", "steering"), ACKERMANN.parameters
)

# Skid-steer, four wheels on two sides: the wheels slip sideways when it turns, so the
# track that explains its rotation (effective) is wider than the geometric one, and the
# radii that explain its travel (effective) differ a little from the tyres' own.
SKID_STEER = ModelParams(
    "skid_steer",
    ("front_left", "rear_left", "front_right", "rear_right"),
    (*_WHEEL_RADII, ParameterInfo("effective_track", positive=True, bound=0.1, hint=_SPIRAL)),
)

_SWAY = "sway sideways while driving the spiral pair (selfcal manoeuvre plans it)"

# Mecanum, four wheels (rollers at 45 deg), origin at the centre: radius r, half-length
# plus half-width k, and the share of the lateral speed its rollers really give.
MECANUM = ModelParams(
    "mecanum",
    ("front_left", "front_right", "rear_left", "rear_right"),
    (
        ParameterInfo("wheel_radius", positive=True, bound=0.004,
                      hint="drive a longer distance"),
        ParameterInfo("half_length_plus_width", positive=True, bound=0.03, hint=_SPIRAL),
        ParameterInfo("lateral_scale", unit="", positive=True, default=1.0, bound=0.05,
                      hint=_SWAY),
    ),
    Manoeuvre(SPIRAL_PAIR + ", swaying sideways left and right all along", sway=0.4),
    lateral=True,
)

# A tricycle whose steering offset differs between forward and reverse driving (backlash
# in the steering gear, as some AGVs show).
TRICYCLE_ASYMMETRIC = ModelParams(
    "tricycle_asymmetric",
    ("wheel", "steering"),
    (
        _WHEEL_DIAMETER,
        _WHEELBASE,
        ParameterInfo("steering_offset_forward", unit="rad", bound=math.radians(2.5),
                      hint="drive the spiral pair forwards"),
        ParameterInfo("steering_offset_reverse", unit="rad", bound=math.radians(2.5),
                      hint="drive the spiral pair in reverse as well"),
        _STEERING_SCALE,
    ),
    Manoeuvre(SPIRAL_PAIR + ", forwards and then once more in reverse", reverse=True),
)

MODELS: dict[str, ModelParams] = {
    m.name: m
    for m in (
        TRICYCLE,
        DIFFERENTIAL,
        ACKERMANN,
        ACKERMANN_DUAL,
        SKID_STEER,
        MECANUM,
        TRICYCLE_ASYMMETRIC,
    )
}


def model_params(name: str) -> ModelParams:
    """The parameter table of model ``name``; ValueError lists the known models."""
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; known models: {sorted(MODELS)}") from None


def parameter(name: str) -> ParameterInfo:
    """The parameter called ``name`` in any model (``front.laser_x``: ``laser_x``'s info);
    KeyError when no model has it."""
    name = base_name(name)
    for model in MODELS.values():
        for info in model.all_parameters():
            if info.name == name:
                return info
    raise KeyError(name)


def is_angle(name: str) -> bool:
    """Whether a parameter is an angle (rad in code, deg for people)."""
    try:
        return parameter(name).angle
    except KeyError:
        return False


def human_unit(name: str) -> tuple[float, str]:
    """Factor and unit that show a parameter to a person: deg, ms, mm, or unitless."""
    try:
        return parameter(name).human()
    except KeyError:
        return 1e3, "mm"


def hint(name: str, model: str | None = None) -> str:
    """The manoeuvre that makes parameter ``name`` observable; with ``model``, that
    model's own parameter and, when it needs more than the spiral pair, its manoeuvre."""
    if model in MODELS:
        m = MODELS[model]
        for info in m.all_parameters():
            if info.name == base_name(name):
                extra = "" if m.manoeuvre.description == SPIRAL_PAIR else (
                    f" (model {m.name} needs {m.manoeuvre.description})"
                )
                return info.hint + extra
    try:
        return parameter(name).hint
    except KeyError:
        return "drive more varied motion"


# The laser's pose on the robot, in this order wherever it is an (x, y, yaw) vector.
LASER_POSE = ("laser_x", "laser_y", "laser_yaw")


def laser_pose(params: Mapping[str, float], laser: str | None = None) -> tuple[float, float, float]:
    """The laser's pose on the robot (x, y in m, yaw in rad) from a parameter dict; with
    ``laser``, that laser's (``<laser>.laser_x`` ...)."""
    names = [n if laser is None else f"{laser}.{n}" for n in LASER_POSE]
    missing = [k for k in names if k not in params]
    if missing:
        raise KeyError(f"the result has no {', '.join(missing)}")
    x, y, yaw = (float(params[n]) for n in names)
    return x, y, yaw


def joint_clock(laser_times: Any, params: Mapping[str, float]) -> Any:
    """Laser-clock times (s; a float or an array) on the joint clock: minus time_offset."""
    return laser_times - params.get("time_offset", 0.0)


def laser_view(params: Mapping[str, float], laser: str) -> dict[str, float]:
    """One laser's parameters under the single-laser names (``front.laser_x`` ->
    ``laser_x``), beside the kinematic ones (the other lasers' left out)."""
    out = {n: v for n, v in params.items() if laser_of(n) is None}
    prefix = laser + "."
    out.update({n[len(prefix):]: v for n, v in params.items() if n.startswith(prefix)})
    return out
