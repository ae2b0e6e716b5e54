"""A complete, commented robot file for a model, for ``selfcal init``.

Generated from data, never a second copy of the numbers: each parameter's unit, default
and typical box from ``contract.params``; the joint names and starting values of that
model's reference robot (the simulator's, ``drivers.sim.simulate.REFERENCE``) marked to be
measured; the driver and daemon defaults from ``contract.sections``. The NAV350's time
offset is estimated: an answer leaves some unknown time after its sweep ends (the sensor
computes its pose first), so the mapped scan stamps run late by that much.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from contract.params import ModelParams, ParameterInfo, model_params
from contract.sections import AgentSection, ZenohSection
from drivers.nav350.config import Nav350Config
from drivers.sim.simulate import REFERENCE

TIME_OFFSET_BOX_S = 0.1  # s: the NAV350's answer latency is unknown, about this at most

# The reference DBCs' joint messages (drivers/can/*.dbc), by joint role.
_REFERENCE_CAN = {
    "wheel": ("TractionTPDO1", "PositionActual"),
    "steering": ("SteeringTPDO1", "SteeringAngle"),
    "left": ("LeftTPDO1", "PositionActual"),
    "right": ("RightTPDO1", "PositionActual"),
}


def _num(value: float) -> str:
    """A TOML float with at most 6 significant digits."""
    return repr(float(f"{value:.6g}"))


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str | Path):
        return f'"{v}"'
    if isinstance(v, float):
        return _num(v)
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return str(v)


def _defaults(obj: Any) -> dict[str, Any]:
    """A settings object's fields and default values (dataclass or pydantic model)."""
    if isinstance(obj, BaseModel):
        return {name: getattr(obj, name) for name in type(obj).model_fields}
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def _unit(info: ParameterInfo) -> str:
    return {"rad": "deg", "m": "m", "s": "s"}.get(info.unit, "unitless")


def _key(info: ParameterInfo) -> str:
    return f"{info.name}_deg" if info.angle else info.name


def _shown(info: ParameterInfo, value: float) -> str:
    return _num(math.degrees(value) if info.angle else value)


def _parameter_lines(
    model_params: ModelParams, ref: dict[str, Any], nav350: bool
) -> tuple[list[str], list[str]]:
    """The [initial] and [bounds] lines: every parameter, its unit and where it comes from."""
    initial, bounds = [], []
    for info in model_params.all_parameters():
        key = f"{_key(info):<23} "
        if info.name == "time_offset":
            initial.append(f"{key}= 0.0        # s, laser clock minus joint clock")
            box = TIME_OFFSET_BOX_S if nav350 else info.bound
            why = (
                "a NAV350 answer leaves an unknown time after its sweep ends: estimated"
                if nav350 else "estimated"
            )
            bounds.append(f"{key}= {_num(box)}   # s; {why}")
            continue
        value = ref["initial"].get(info.name, info.default)
        unit = _unit(info)
        if info.name not in ref["initial"] and info.default is not None:
            # optional and the reference robot does not estimate it: offered, commented
            initial.append(f"# {key}= {_shown(info, info.default):<8} # {unit}; optional: "
                           "uncomment here and in [bounds] to estimate it")
            bounds.append(f"# {key}= {_shown(info, info.bound):<8} # {unit}; typical box")
            continue
        if info.default is None:
            note = f"{unit}; required: MEASURE yours (the reference robot's value)"
        else:
            note = f"{unit}; optional, default {_shown(info, info.default)}"
        initial.append(f"{key}= {_shown(info, value):<10} # {note}")
        fixed = ref["bounds"].get(info.name, info.bound) == 0.0
        box = 0.0 if fixed else info.bound
        why = (
            "fixed: the reference robot measures it (docs/models.md)" if fixed
            else "typical box"
        )
        bounds.append(f"{key}= {_shown(info, box):<10} # {unit}; {why}")
    return initial, bounds


def _can_lines(model_params: ModelParams) -> list[str]:
    """A commented [can] section: the reference DBC's messages, or one table per role."""
    roles = model_params.joint_roles
    lines = [
        "# [can]                            # the CAN bus with the joints (python-can + DBC)",
        '# interface = "socketcan"          # any python-can interface; socketcand: host, port',
        '# channel = "can0"',
        "# bitrate = 500000",
    ]
    if roles == ("wheel", "steering"):
        lines += [
            "# [can.wheel]                      # the reference DBC (drivers/can/reference.dbc)",
            '# message = "TractionTPDO1"',
            '# signal = "PositionActual"',
            "# counts_per_rev = 8192            # per motor revolution",
            "# gear_ratio = 20",
            "# [can.steering]",
            '# message = "SteeringTPDO1"',
            '# signal = "SteeringAngle"',
            '# unit = "deg"',
            '# status_signal = "SteeringStatus"',
        ]
        return lines
    if set(roles) <= set(_REFERENCE_CAN):
        lines.append('# dbc = "differential.dbc"         # copy drivers/can/differential.dbc here')
    else:
        lines.append('# dbc = "my_robot.dbc"             # your DBC, relative to this file')
    for role in roles:
        message, signal = _REFERENCE_CAN.get(
            role, (f"{role.title().replace('_', '')}TPDO1", "PositionActual")
        )
        lines.append(f"# [can.joints.{role}]")
        if role == "steering":
            lines += ['# kind = "angle"', f'# message = "{message}"', f'# signal = "{signal}"',
                      '# unit = "deg"']
        else:
            lines += ['# kind = "counter"', f'# message = "{message}"', f'# signal = "{signal}"',
                      "# counts_per_rev = 163840"]
    return lines


def _section(name: str, values: dict[str, Any], skip: tuple[str, ...] = ()) -> list[str]:
    lines = [f"# [{name}]"]
    for key, value in values.items():
        if key in skip or isinstance(value, dict | BaseModel) or dataclasses.is_dataclass(value):
            continue
        if value is None:
            continue
        lines.append(f"# {key} = {_value(value)}")
    return lines


def robot_file(model: str, robot_id: str = "my-robot") -> str:
    """The robot file text for ``model`` (ValueError names the known models)."""
    described = model_params(model)  # its parameters, joint roles and manoeuvre
    ref = REFERENCE[model]
    initial, bounds = _parameter_lines(described, dict(ref), nav350=True)
    nav = _defaults(Nav350Config(host="192.168.1.10"))
    nav["password"] = f"{nav['password']:08X}"
    agent = _defaults(AgentSection())
    detector = _defaults(AgentSection().detector)
    gates = _defaults(AgentSection().gates)
    watch = _defaults(AgentSection().watch)
    zenoh = _defaults(ZenohSection())
    lines = [
        f"# selfcal robot file for a {model} robot, written by `selfcal init`.",
        "# Replace each value marked MEASURE with your robot's, uncomment and set the",
        "# sections of your NAV350 and CAN bus, then: selfcal doctor --robot THIS_FILE",
        f"# The calibration manoeuvre this model needs: {described.manoeuvre.description}.",
        "",
        "[robot]",
        f'id = "{robot_id}"',
        f'model = "{model}"',
        "",
        "[joints]                   # the JointState name of each joint, by role",
        *(f'{role} = "{ref["joints"][role]}"' for role in described.joint_roles),
        "",
        "[initial]                  # the starting guess: SI, degrees where the key says _deg",
        *initial,
        "",
        "[bounds]                   # half-widths of the search box, same units; 0 = fixed",
        *bounds,
        "",
        "[topics]",
        'scan = "/scan"',
        'joints = "/joint_states"',
        '# laser_pose = "/laser_pose"       # a laser pose stream instead of scans',
        "",
        "# [calibration]                    # engine settings; all optional",
        "# segment_length = 0.5             # m between key instants (default: from the data)",
        "",
        "# [nav350]                         # the SICK NAV350 (CoLa-A port 2111, CoLa-B 2112)",
        *_section("nav350", nav)[1:],
        "",
        *_can_lines(described),
        "",
        *_section("agent", agent, skip=("log_dir",)),
        '# log_dir = "<state_dir>/logs"',
        *_section("agent.detector", detector),
        *_section("agent.gates", gates),
        "# [agent.gates.max_sigma]          # per parameter, SI; _deg for angles",
        *_section("agent.watch", watch),
        "# [agent.watch.min_change]         # per parameter, SI; _deg for angles",
        "",
        *_section("zenoh", zenoh),
    ]
    return "\n".join(lines) + "\n"
