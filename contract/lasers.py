"""``[lasers.<name>]``: several lasers on one robot, each its topic, frame and parameters.

Without ``[lasers]`` the robot has one laser, on ``[topics] scan``, its keys ``laser_x``,
``laser_y``, ``laser_yaw``, ``time_offset`` (as ever). With it, each laser has a table
(``topic``, ``frame_id``) and its keys in ``[initial]``/``[bounds]`` are TOML dotted keys,
``front.laser_x = 0.45`` (a table per laser, flattened here to ``front.laser_x``).
"""

from __future__ import annotations

import re
from typing import Any

from pydantic import Field

from contract.schema import Problems, Section, Text, check, table

NAME = re.compile(r"[a-z][a-z0-9_]*\Z")


class LaserSection(Section):
    """``[lasers.<name>]``: where one laser's scans are and the frame it is named by."""

    topic: Text = Field(json_schema_extra={"hint": " (the laser's LaserScan topic)"})
    frame_id: Text | None = None  # default: the laser's name


def read_lasers(problems: Problems, given: object) -> dict[str, LaserSection]:
    """The ``[lasers]`` tables by name, in file order (absent: empty)."""
    lasers_t = table(problems, ("lasers",), given)
    if not lasers_t:
        if given is not None and lasers_t == {}:
            problems.add(("lasers",), "names no laser: give [lasers.<name>] with its topic")
        return {}
    out: dict[str, LaserSection] = {}
    topics: dict[str, str] = {}
    for name, value in lasers_t.items():
        path = ("lasers", name)
        if not NAME.match(name):
            problems.add(("lasers",), f"laser name {name!r} must be lower case letters, "
                         "digits and _ (starting with a letter)")
            continue
        t = table(problems, path, value)
        if t is None:
            continue
        section = check(LaserSection, problems, path, t)
        if section is None:
            continue
        if not section.topic.startswith("/"):
            problems.add(
                path, f"topic must be a topic name starting with '/', got {section.topic!r}"
            )
            continue
        if section.topic in topics:
            problems.add(path, f"topic {section.topic!r} is laser {topics[section.topic]!r}'s too")
            continue
        topics[section.topic] = name
        out[name] = section if section.frame_id else section.model_copy(update={"frame_id": name})
    return out


def flatten(
    problems: Problems, section: tuple[str, ...], given: dict[str, Any] | None,
    lasers: dict[str, LaserSection],
) -> dict[str, Any] | None:
    """A parameter table with each laser's sub-table as dotted names (``front.laser_x``);
    a sub-table of no laser is a problem."""
    if given is None:
        return None
    out: dict[str, Any] = {}
    for key, value in given.items():
        if not isinstance(value, dict):
            out[key] = value
            continue
        if key not in lasers:
            known = sorted(lasers)
            problems.add(
                section,
                f"unknown laser {key!r} (in {key}.<key>); known lasers: {known}"
                if known else f"{key}.<key>: a laser's keys need its table [lasers.{key}]",
            )
            continue
        for sub, v in value.items():
            if isinstance(v, dict):
                problems.add(section, f"{key}.{sub} must be a value, got a table")
            else:
                out[f"{key}.{sub}"] = v
    return out
