"""`selfcal fake-nav350 [--port 2111] [--framing cola-a] [--log LOG.mcap]`: a fake sensor.

Serves the NAV350 protocol on loopback (unless ``--host`` says otherwise) from scans
replayed out of a log, or from the simulator's world when no log is given, until Ctrl-C.
Also runnable as ``python -m agent.commands.fake_nav350``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from agent.commands import standalone, stop_on_signals
from agent.states import ExitCode
from drivers.nav350.defaults import DEFAULT_PORTS

if TYPE_CHECKING:
    from drivers.nav350.scanfeed import ScanFeed


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default loopback)")
    p.add_argument("--port", type=int, help="TCP port, 0 = any free (default 2111 / 2112)")
    p.add_argument("--framing", choices=sorted(DEFAULT_PORTS), default="cola-a")
    p.add_argument("--log", type=Path, help="MCAP log whose scans are replayed (looping)")
    p.add_argument("--topic", default="/scan", help="scan topic in --log (default /scan)")
    p.add_argument("--pose-topic", help="PoseStamped topic in --log served as the sensor pose")
    p.add_argument("--rate", type=float, default=8.0, help="revolutions per second (8)")
    p.add_argument("--seed", type=int, default=0, help="world seed when no --log is given")
    p.add_argument("--clock-start-ms", type=int, default=0, help="sensor clock at start (ms)")
    p.add_argument("--drift-ppm", type=float, default=0.0, help="sensor clock rate error")
    p.add_argument(
        "--nagle", action="store_true",
        help="as some devices: Nagle on, the sMA and the sAN sent as two TCP segments",
    )
    p.add_argument(
        "--refuse-navigation", action="store_true",
        help="refuse navigation mode (mNEVAChangeState error 3), as a device without a map",
    )


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fake-nav350", help="serve a fake NAV350 (replayed log or sim world)")
    add_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from contract.mcap_reader import LogError
    from drivers.nav350.fake import FakeNav350
    from drivers.nav350.scanfeed import ReplayFeed, WorldFeed

    if not 0 < args.rate <= 100:
        print(f"selfcal: bad input: --rate {args.rate} is outside 0..100 Hz", file=sys.stderr)
        return ExitCode.BAD_INPUT
    port = DEFAULT_PORTS[args.framing] if args.port is None else args.port
    if not 0 <= port <= 65535:
        print(f"selfcal: bad input: --port {port} is outside 0..65535", file=sys.stderr)
        return ExitCode.BAD_INPUT
    try:
        feed: ScanFeed
        if args.log is not None:
            replay = ReplayFeed.from_log(args.log, args.topic, args.pose_topic)
            feed, what = replay, f"{replay.count} scans from {args.log}"
        else:
            feed = WorldFeed(rate_hz=args.rate, seed=args.seed)
            what = f"simulated world (seed {args.seed})"
    except (LogError, ValueError) as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    fake = FakeNav350(
        feed,
        host=args.host,
        port=port,
        framing=args.framing,
        rate_hz=args.rate,
        clock_start_ms=args.clock_start_ms % (1 << 32),
        clock_drift_ppm=args.drift_ppm,
        nagle=args.nagle,
        refuse_navigation=args.refuse_navigation,
    )
    try:
        fake.start()
    except OSError as exc:
        print(f"selfcal: cannot listen on {args.host}:{port}: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    stop = stop_on_signals()
    print(f"fake NAV350 listening on {args.host}:{fake.port} ({args.framing}), {what}", flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        fake.stop()
    print(f"fake NAV350 stopped: {dict(fake.stats)}", flush=True)
    return ExitCode.OK


def main(argv: list[str] | None = None) -> int:
    return standalone("fake-nav350", __doc__, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
