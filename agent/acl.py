"""A robot's zenoh access-control list: technicians may trigger, the fleet may only watch.

``robot_acl`` builds the ``access_control`` block for the robot's own zenoh node (the
robot's config file): default deny; the fleet may subscribe to and query status,
calibration, history, drift and watch, and see the liveliness token; technicians may do
that and query ``trigger`` (so only they may apply). Nobody may put, delete or declare
anything on the robot. Wildcards over the robot chunk (``selfcal/*/status``) are allowed
for reading so that fleet views work.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from agent.api import check_robot_id, robot_keys


def _names(users: Sequence[str], what: str) -> list[str]:
    names = list(users)
    for name in names:
        if not isinstance(name, str) or not name or ":" in name or not name.isprintable() \
                or name != name.strip():
            raise ValueError(f"{what} user name {name!r} must be non-empty, without ':' or spaces")
    return names


def _rule(rule_id: str, flow: str, messages: list[str], keys: list[str]) -> dict[str, Any]:
    return {"id": rule_id, "permission": "allow", "flows": [flow], "messages": messages,
            "key_exprs": keys}


def robot_acl(robot_id: str, technicians: Sequence[str] = (),
              fleet: Sequence[str] = ()) -> dict[str, Any]:
    """The ``access_control`` block of robot ``robot_id``'s zenoh configuration."""
    mine, any_robot = robot_keys(check_robot_id(robot_id)), robot_keys("*")
    technicians = _names(technicians, "technician")
    fleet = _names(fleet, "fleet")
    data = [k for ks in (mine, any_robot)
            for k in (ks.status, ks.calibration, ks.history, ks.drift, ks.watch)]
    alive = [mine.alive, any_robot.alive]
    rules = [
        _rule("read-ask", "ingress", ["declare_subscriber", "query"], data),
        _rule("read-hear", "egress", ["put", "reply", "declare_queryable"], data),
        _rule("alive-ask", "ingress", ["declare_liveliness_subscriber", "liveliness_query"],
              alive),
        _rule("alive-hear", "egress", ["liveliness_token", "reply"], alive),
        _rule("trigger-ask", "ingress", ["query"], [mine.trigger]),
        _rule("trigger-hear", "egress", ["reply", "declare_queryable"], [mine.trigger]),
    ]
    read = ["read-ask", "read-hear", "alive-ask", "alive-hear"]
    subjects, policies = [], []
    if technicians:
        subjects.append({"id": "technicians", "usernames": technicians})
        policies.append({"id": "technicians-trigger-and-read", "subjects": ["technicians"],
                         "rules": [*read, "trigger-ask", "trigger-hear"]})
    if fleet:
        subjects.append({"id": "fleet", "usernames": fleet})
        policies.append({"id": "fleet-read", "subjects": ["fleet"], "rules": read})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def acl_json5(robot_id: str, technicians: Sequence[str] = (), fleet: Sequence[str] = ()) -> str:
    """``{access_control: ...}`` as JSON5 text (plain JSON, which JSON5 reads) to paste."""
    block = robot_acl(robot_id, technicians, fleet)
    head = f"// selfcal zenoh-acl {robot_id}: paste into the robot's zenoh configuration\n"
    return head + json.dumps({"access_control": block}, indent=2) + "\n"
