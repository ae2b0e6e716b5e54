"""The fleet-side commands' Zenoh flags (``--connect``, ``--config``, ``--timeout``) and
their defaults, importable without zenoh (``selfcal --help``); ``agent.zenoh_config``
turns them into a session configuration."""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ENV = "ZENOH_CONFIG"
DEFAULT_TIMEOUT = 5.0


def add_client_arguments(parser: argparse.ArgumentParser) -> None:
    """``--connect``, ``--config`` and ``--timeout``, shared by the fleet-side commands."""
    parser.add_argument(
        "--connect", action="append", metavar="ENDPOINT",
        help=f"zenoh endpoint of the robot or a router (default {DEFAULT_ENDPOINT}; repeatable)",
    )
    parser.add_argument(
        "--config", type=Path, metavar="FILE",
        help=f"zenoh JSON5 configuration (TLS, credentials); default ${ENV}",
    )
    parser.add_argument(
        "--timeout", type=float, metavar="S",
        help=f"seconds to wait for the connection and for an answer (default {DEFAULT_TIMEOUT:g})",
    )
