"""The NAV350 checks: reachable, login, navigation mode, scans (rate, beams), its clock
(settled, drift) and the answer latency, through the driver's own link."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from agent.doctor.check import Check, fail, ok, warn
from drivers.nav350.clock import SensorClock
from drivers.nav350.probe import Nav350Error, Nav350Probe
from drivers.nav350.telegrams import ERROR_CODES
from drivers.unwrap import CounterUnwrapper

if TYPE_CHECKING:
    from contract.robotfile import RobotFile

LATENCY_POLLS = 8
SLOW_ANSWER_S = 0.02  # a poll answered at once taking longer: a stall or a slow link
RATE_TOLERANCE = 0.1  # share of the configured scan rate
DRIFT_WARN_PPM = 200.0  # a NAV350's crystal is tens of ppm


@dataclass
class Nav350Facts:
    """What the clock check needs: the answer latency (s), None when not measured."""

    latency_s: float | None = None
    checks: list[Check] = field(default_factory=list)


def _each(spec: RobotFile, seconds: float) -> Nav350Facts:
    """The checks of every laser's NAV350, each check named with its laser; the slowest
    answer latency."""
    facts = Nav350Facts()
    for name, cfg in spec.nav350.items():
        one = check_nav350(replace(spec, nav350=cfg), seconds)
        facts.checks += [replace(c, name=f"{c.name} ({name})") for c in one.checks]
        seen = [x for x in (facts.latency_s, one.latency_s) if x is not None]
        facts.latency_s = max(seen) if seen else None
    return facts


def check_nav350(spec: RobotFile, seconds: float) -> Nav350Facts:
    """Every NAV350 check of ``spec``'s ``[nav350]``, stopping at the first failure."""
    if isinstance(spec.nav350, dict):  # [nav350.<laser>]: each checked, named by its laser
        return _each(spec, seconds)
    cfg = spec.nav350
    assert cfg is not None
    facts = Nav350Facts()
    out = facts.checks
    where = f"{cfg.host}:{cfg.port} ({cfg.framing})"
    probe = Nav350Probe(cfg)
    try:
        try:
            took = probe.connect()
        except Nav350Error as exc:
            out.append(fail("nav350 reachable", f"{where}: {exc}",
                            "check [nav350] host and port, the cable and the sensor's address "
                            "(SOPAS ET), and that nothing else holds its connection"))
            return facts
        out.append(ok("nav350 reachable", f"{where} accepted the connection in "
                      f"{took * 1e3:.1f} ms", connect_s=took))
        if not probe.login():
            out.append(fail("nav350 login", f"SetAccessMode level {cfg.access_level} refused",
                            "set [nav350] password and access_level (level 3, factory "
                            "password F4724744)"))
            return facts
        out.append(ok("nav350 login", f"access level {cfg.access_level} granted"))
        probe.formats()
        err, mode = probe.navigation()
        if err != 0 or mode != 4:
            out.append(fail("nav350 navigation mode",
                            f"mNEVAChangeState 4 refused: error {err} "
                            f"({ERROR_CODES.get(err, '?')}), mode {mode}",
                            "the sensor needs a layer with its reflector map "
                            "([nav350] layer; check it in SOPAS ET)"))
            return facts
        out.append(ok("nav350 navigation mode", f"mode 4 (navigation), layer {cfg.layer}"))
        out += _scans(probe, cfg, seconds)
        if out[-1].status == "FAIL":
            return facts
        facts.latency_s, latency = _latency(probe)
        out.append(latency)
        out.append(_time_offset_box(spec))
    except Nav350Error as exc:
        out.append(fail("nav350 session", f"{where}: {exc}",
                        "see the sensor's state in SOPAS ET; power-cycle it if it hangs"))
    finally:
        probe.close()
    return facts


def _scans(probe, cfg, seconds: float) -> list[Check]:  # noqa: ANN001 - the probe, its config
    """Poll as the driver does for ``seconds``: rate, beams, clock settled and drift."""
    clock = SensorClock(min_span_s=max(1.0, 0.6 * seconds))
    unwrap = CounterUnwrapper(32)
    stamps, beams, codes = [], set(), []
    first = None
    settled_after = None
    end = time.monotonic() + seconds
    n = 0
    while time.monotonic() < end or n < 3:
        a = probe.poll(1)
        n += 1
        codes.append(a.data.error_code)
        if a.data.error_code == 1:
            return [fail("nav350 scans", "answers say 'wrong operating mode' (error 1)",
                         "the sensor left navigation mode: check its layer and map")]
        dist = a.data.channel("DIST1")
        if dist is None or not len(dist.values):
            continue
        first = first if first is not None else dist
        beams.add(len(dist.values))
        ms = unwrap.update(dist.timestamp_ms)
        stamps.append(ms)
        sweep_end = int(dist.timestamp_ms + round(1000.0 * cfg.scan_period)) % (1 << 32)
        clock.update(sweep_end, a.host_ns)
        if settled_after is None and clock.settled:
            settled_after = n
        if n > 10_000:
            break
    if first is None:
        return [fail("nav350 scans", f"{n} answers, none with a scan (DIST1)",
                     "the driver asks for scans (NAVScanDataFormat 1 1): check the sensor's "
                     "firmware and its data output settings")]
    out = []
    period_ms = float(np.median(np.diff(stamps))) if len(stamps) > 1 else math.nan
    rate = 1000.0 / period_ms if period_ms > 0 else math.nan
    res = first.angle_res_mdeg / 1000.0
    text = (f"{len(stamps)} scans in {seconds:g} s at {rate:.2f} Hz, {sorted(beams)} beams "
            f"every {res:g} deg")
    if not math.isfinite(rate) or abs(rate - cfg.scan_rate) > RATE_TOLERANCE * cfg.scan_rate:
        out.append(warn("nav350 scans", f"{text}; the robot file says scan_rate "
                        f"{cfg.scan_rate:g} Hz", f"set [nav350] scan_rate = {rate:.0f}",
                        rate_hz=rate))
    elif len(beams) > 1:
        out.append(warn("nav350 scans", f"{text}: the beam count changes",
                        "set one fixed angular resolution in SOPAS ET", rate_hz=rate))
    else:
        out.append(ok("nav350 scans", text, rate_hz=rate, beams=sorted(beams)[0]))
    bad = [c for c in codes if c not in (0, 4)]
    if bad:
        out.append(warn("nav350 answers", f"{len(bad)} of {len(codes)} answers with an error "
                        f"code ({sorted(set(bad))})", "see the sensor's state in SOPAS ET"))
    if settled_after is None:
        out.append(fail("nav350 clock", f"the clock mapping did not settle in {n} answers",
                        "answers arrive too irregularly: check the network (a switch, Wi-Fi) "
                        "and give --seconds more"))
        return out
    span = (stamps[-1] - stamps[0]) / 1000.0
    ppm = clock.drift * 1e6
    # The answers' 1 ms stamps and jitter: a drift known to about 2 ms over the span.
    unc = 2e-3 / max(span, 1e-3) * 1e6
    text = f"settled after {settled_after} answers"
    if span < clock.min_span_s:
        out.append(ok("nav350 clock", f"{text}; drift not measured (give --seconds 10 or "
                      "more)"))
    elif abs(ppm) - unc > DRIFT_WARN_PPM:
        out.append(warn("nav350 clock", f"{text}; drift {ppm:+.0f} +- {unc:.0f} ppm over "
                        f"{span:.0f} s", "the driver follows it, but a sensor clock this far "
                        "off is unusual: check the sensor", drift_ppm=ppm))
    else:
        out.append(ok("nav350 clock", f"{text}; drift {ppm:+.0f} +- {unc:.0f} ppm over "
                      f"{span:.1f} s", drift_ppm=ppm))
    return out


def _latency(probe) -> tuple[float, Check]:  # noqa: ANN001
    """Round trips of polls answered at once: how late an answer leaves and arrives."""
    trips = [probe.poll(0).round_trip_s for _ in range(LATENCY_POLLS)]
    median, worst = float(np.median(trips)), float(np.max(trips))
    text = (f"answer latency {median * 1e3:.1f} ms median, {worst * 1e3:.1f} ms at most "
            f"({LATENCY_POLLS} polls answered at once)")
    if median > SLOW_ANSWER_S:
        return median, warn(
            "nav350 latency", text + "; the scan stamps run late by about that much",
            "a network or the sensor holding answers (Nagle and delayed ACK: ~40 ms); "
            "estimate time_offset ([bounds] time_offset = 0.1)", latency_s=median,
        )
    return median, ok("nav350 latency", text, latency_s=median, max_s=worst)


def _time_offset_box(spec: RobotFile) -> Check:
    box = spec.bounds.get("time_offset", 0.0)
    if box <= 0.0:
        return warn("nav350 time offset", "time_offset is fixed: a NAV350 answer leaves an "
                    "unknown time after its sweep ends, so the scan stamps run late by it",
                    "estimate it: [initial] time_offset = 0.0, [bounds] time_offset = 0.1")
    return ok("nav350 time offset", f"estimated within +-{box * 1e3:.0f} ms", box_s=box)
