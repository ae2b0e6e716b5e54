"""Quality gates: each gate refuses what it should, with a reason naming the parameter."""

from __future__ import annotations

import copy
import math

import pytest

from agent.gates import evaluate
from contract.sections import GatesSection


def _good() -> dict:
    return {
        "parameters": {"wheel_diameter": 0.1525, "laser_yaw": math.radians(0.5)},
        "uncertainty": {"wheel_diameter": 2e-5, "laser_yaw": math.radians(0.01)},
        "cost": {"initial": 900.0, "final": 120.0},
        "pairs": 70,
        "rejected_pairs": 3,
        "observable": True,
        "unobservable": [],
        "at_edge": [],
    }


LIMITS = GatesSection(max_sigma={"wheel_diameter": 1e-3, "laser_yaw": math.radians(0.3)})


def test_a_good_result_passes() -> None:
    assert evaluate(_good(), None, LIMITS) == []


@pytest.mark.parametrize(
    ("change", "phrase"),
    [
        ({"observable": False, "unobservable": ["laser_x"]}, "unobservable: laser_x"),
        ({"at_edge": ["wheelbase"]}, "wheelbase ended at the edge"),
        ({"uncertainty": {"wheel_diameter": 5e-3, "laser_yaw": 1e-4}}, "wheel_diameter sigma 5 mm"),
        (
            {"uncertainty": {"wheel_diameter": 1e-5, "laser_yaw": math.radians(1)}},
            "laser_yaw sigma 1 deg",
        ),
        ({"cost": {"initial": 100.0, "final": 130.0}}, "cost not reduced"),
        ({"pairs": 30, "rejected_pairs": 40}, "40 of 70 pairs rejected"),
        ({"pairs": 0, "rejected_pairs": 0}, "no pairs"),
    ],
)
def test_each_gate_refuses_with_its_reason(change: dict, phrase: str) -> None:
    result = {**_good(), **change}
    reasons = evaluate(result, None, LIMITS)
    assert any(phrase in r for r in reasons), reasons


def test_a_jump_of_many_sigma_with_little_gain_is_refused() -> None:
    current = copy.deepcopy(_good())
    result = copy.deepcopy(_good())
    result["parameters"]["wheel_diameter"] += 10 * 2e-5 * math.sqrt(2)  # 10 combined sigma
    result["cost"] = {"initial": 200.0, "final": 150.0}  # 25 % gain
    reasons = evaluate(result, current, LIMITS)
    assert any("wheel_diameter moved" in r and "10.0 sigma" in r for r in reasons), reasons
    # The same jump with a large cost gain is a real change (a new wheel): accepted.
    result["cost"] = {"initial": 900.0, "final": 100.0}
    assert evaluate(result, current, LIMITS) == []
    # A small move is fine whatever the gain.
    small = copy.deepcopy(current)
    small["parameters"]["wheel_diameter"] += 2e-5
    small["cost"] = {"initial": 200.0, "final": 199.0}
    assert evaluate(small, current, LIMITS) == []


@pytest.mark.parametrize(
    ("change", "phrase"),
    [
        ({"parameters": {"wheel_diameter": math.nan}}, "parameters.wheel_diameter is nan"),
        ({"parameters": {"wheel_diameter": 10**400}}, "not a finite number"),
        ({"parameters": "x"}, "parameters is not a table"),
        ({"uncertainty": {"laser_yaw": "1"}}, "uncertainty.laser_yaw is '1'"),
        ({"cost": {"initial": [1, 2], "final": 1.0}}, "cost.initial is [1, 2]"),
        ({"pairs": None}, "pairs is None, not a count"),
        ({"rejected_pairs": 10**400}, "not a count"),
        ({"at_edge": "wheelbase"}, "at_edge is 'wheelbase'"),
    ],
)
def test_a_malformed_result_is_refused_for_that_and_raises_nothing(
    change: dict, phrase: str
) -> None:
    reasons = evaluate({**_good(), **change}, _good(), LIMITS)
    assert len(reasons) == 1 and reasons[0].startswith("malformed result:"), reasons
    assert phrase in reasons[0]
    assert evaluate([], None, LIMITS) == ["malformed result: not a JSON object"]  # type: ignore[arg-type]
