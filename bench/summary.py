"""Print the latest results (bench/results/*.json) as Markdown tables, for docs/benchmarks.md.

python -m bench.summary
"""

from __future__ import annotations

import json
import sys

from bench import accuracy, reference, sensitivity, speed
from bench.common import RESULTS


def _load(name: str) -> dict | None:
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text("utf-8")) if path.exists() else None


def main() -> int:
    acc, rep = _load("accuracy"), _load("repeatability")
    sens, spd, ref = _load("sensitivity"), _load("speed"), _load("reference")
    for name, data in (
        ("accuracy", acc),
        ("sensitivity", sens),
        ("speed", spd),
        ("reference", ref),
    ):
        if data:
            print(f"<!-- {name}: {data['context']['time']}, commit {data['context']['commit']} -->")
    if acc and rep:
        print(accuracy.report({"monte_carlo": acc, "repeatability": rep}), "\n")
    geo = _load("geometries")
    if geo:
        print(f"<!-- geometries: {geo['context']['time']}, commit {geo['context']['commit']} -->")
        print(accuracy.geometries_report(geo), "\n")
    if sens:
        print(sensitivity.report(sens["scans"], sens["censi"]), "\n")
    if spd:
        print(speed.report(spd), "\n")
    if ref:
        print(reference.report(ref))
    return 0


if __name__ == "__main__":
    sys.exit(main())
