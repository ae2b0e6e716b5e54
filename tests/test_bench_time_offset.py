"""bench.time_offset and the manoeuvre with short stops: each stop gives the clock offset
pairs of its own (the key instants include the standstills)."""

from __future__ import annotations

import pytest

from bench.common import parallel
from bench.time_offset import OFFSET, config, main, manoeuvres, report, run, summary
from drivers.sim import drive as dv


def test_with_stops_cuts_the_spiral_without_changing_it():
    leg = dv.calibration_legs()[0]
    parts = dv.with_stops(leg, stops=2, pause=0.5)
    spirals = [p for p in parts if isinstance(p, dv.Spiral)]
    assert [type(p) for p in parts] == [dv.Spiral, dv.Stop, dv.Spiral, dv.Stop, dv.Spiral]
    assert sum(s.turns for s in spirals) == pytest.approx(leg.turns)
    assert spirals[0].r_start == leg.r_start and spirals[-1].r_end == pytest.approx(leg.r_end)
    ends = [(a.r_end, b.r_start) for a, b in zip(spirals, spirals[1:], strict=False)]
    assert all(end == pytest.approx(start) for end, start in ends)
    assert {s.direction for s in spirals} == {leg.direction}


def test_stops_give_the_offset_pairs_of_its_own():
    results = {}
    for name, drive in manoeuvres("tricycle", stops=2, pause=1.0).items():
        cfgs = [config("tricycle", "urg04lx", 6000 + k, 0.01, drive) for k in range(2)]
        results[name] = summary(parallel(run, cfgs, 2))
    plain, stops = results.values()
    assert plain["runs"] == stops["runs"] == 2
    # the start and the stop only, against a pair into and out of each of 3 stops more
    assert plain["effective_pairs"] < 3.0 and stops["effective_pairs"] > 2.0 * plain[
        "effective_pairs"]
    assert stops["pairs"] > plain["pairs"]
    assert abs(stops["rms"][OFFSET]) < 0.02  # s: found, not at the search bound (0.3 s)
    text = report(results)
    assert "plain" in text and "2 stops inwards, 1 at the turn" in text


def test_main_refuses_a_manoeuvre_without_stops(capsys):
    with pytest.raises(SystemExit):
        main(["--stops", "0"])
    assert "--stops" in capsys.readouterr().err
