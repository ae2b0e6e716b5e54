"""The ceiling of a sigma fixed per condition: the coverage a sigma would reach that knew
each condition's true spread, beside today's reported sigma on the same runs.

    python -m bench.coverage_ceiling DIR [DIR ...]

Each DIR holds one study's dumped runs (``python -m bench.coverage ... --dump DIR``), named
by its study.json: model, scanner, first seed (which numbers the runs' conditions) and
stops. A folder dumped before the first seed was written numbers its runs from its lowest
seed. Runs are grouped by scanner, model, parameter and range noise. Each seed set is held
out in turn, and its errors are scored against the RMS error (about the truth) of the same
group in the other sets.

No sigma that is one number per condition can do better than that one. Where its share
beyond 3 sigma is above the ideal, the errors themselves have heavier tails than a
Gaussian's at that condition, and such a sigma cannot reach the ideal at every level. The
ideal printed beside it counts the reference's own noise: with sigma the RMS of n reference
errors, a Gaussian error over it is Student's t with n degrees of freedom.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from bench.common import table
from bench.coverage import IDEAL, LEVELS, STUDY_FILE, condition, dump_record, load_dumps

Group = tuple[str, str, str, float]  # scanner, model, parameter, range noise (m)


@dataclass(frozen=True)
class Study:
    """What a dump folder's study.json says of its runs."""

    directory: str
    model: str
    scanner: str
    first_seed: int | None  # None: written before it was, number from the lowest seed
    stops: int


@dataclass(frozen=True)
class Scored:
    """One parameter of one dumped run: its error and today's reported sigma (SI)."""

    group: Group
    seed_set: int  # the study's first seed
    seed: int
    error: float
    sigma: float


def read_study(directory: str) -> Study:
    """The study of the runs dumped into ``directory``; ValueError naming what is wrong."""
    path = Path(directory) / STUDY_FILE
    try:
        study = json.loads(path.read_text("utf-8"))
        first = study.get("first_seed")
        return Study(directory, str(study["model"]), str(study["scanner"]),
                     None if first is None else int(first), int(study.get("stops", 0)))
    except FileNotFoundError:
        raise ValueError(f"{path}: missing; the folder's model and scanner are unknown") from None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: not a study file ({exc})") from None


def scored_runs(studies: list[Study]) -> list[Scored]:
    """Every dumped run's parameters, each (model, scanner, seed) once, grouped by
    condition; ValueError where the studies mix stops or a study's seeds precede its first."""
    if len({s.stops for s in studies}) > 1:
        raise ValueError("the folders mix manoeuvres (stops "
                         f"{', '.join(str(s) for s in sorted({s.stops for s in studies}))})")
    out: dict[tuple[str, str, int, str], Scored] = {}
    for study in studies:
        dumps = load_dumps([study.directory])
        first = study.first_seed if study.first_seed is not None else dumps[0].seed
        for d in dumps:
            if d.seed < first:
                raise ValueError(f"{study.directory}: seed {d.seed} precedes its first, {first}")
            noise, _, _ = condition(study.scanner, d.seed - first)
            record = dump_record(d)
            for name, error in record["error"].items():
                group = (study.scanner, study.model, name, noise)
                out[(study.scanner, study.model, d.seed, name)] = Scored(
                    group, first, d.seed, error, record["sigma"][name])
    return list(out.values())


def held_out(scored: list[Scored]) -> dict[str, dict]:
    """Per scanner: the runs scored, and for k = 1, 2, 3 the share within k sigma of the
    held-out constant sigma, of today's sigma, and the ideals (exact sigma; a sigma that is
    the RMS of the reference). ValueError where a model has one seed set only."""
    by_group: dict[Group, dict[int, list[Scored]]] = defaultdict(lambda: defaultdict(list))
    for s in scored:
        by_group[s.group][s.seed_set].append(s)
    for group, sets in by_group.items():
        if len(sets) < 2:
            raise ValueError(f"{group[1]} {group[0]}: runs from one seed set only (first seed "
                             f"{next(iter(sets))}); the held-out sigma needs two or more")
    tallies: dict[str, dict[str, np.ndarray]] = {}
    for group, sets in by_group.items():
        t = tallies.setdefault(group[0], {k: np.zeros(len(LEVELS)) for k in
                                          ("constant", "today", "ideal_reference", "runs")})
        for seed_set, runs in sets.items():
            reference = np.array([s.error for other, rs in sets.items() if other != seed_set
                                  for s in rs])
            sigma = math.sqrt(float(np.mean(reference**2)))
            errors = np.array([s.error for s in runs])
            today = errors / np.array([s.sigma for s in runs])
            constant = errors / sigma if sigma > 0 else np.full(len(errors), np.inf)
            for i, k in enumerate(LEVELS):
                t["constant"][i] += np.sum(np.abs(constant) <= k)
                t["today"][i] += np.sum(np.abs(today) <= k)
                t["ideal_reference"][i] += len(runs) * (1.0 - 2.0 * stats.t.sf(k, len(reference)))
                t["runs"][i] += len(runs)
    out = {}
    for scanner, t in sorted(tallies.items()):
        n = t["runs"][0]
        shares = {k: (t[k] / n).tolist() for k in ("constant", "today", "ideal_reference")}
        out[scanner] = {"runs": int(n), "ideal": list(IDEAL), **shares}
    return out


def report(result: dict[str, dict]) -> str:
    """The held-out table per scanner, with the runs beyond 3 sigma each way."""
    lines = []
    for scanner, row in result.items():
        n = row["runs"]
        rows = [[label, *(f"{100 * v:.2f} %" for v in row[key]),
                 f"{n * (1.0 - row[key][-1]):.1f}"]
                for label, key in (("ideal: Gaussian errors, exact sigma", "ideal"),
                                   ("ideal: Gaussian errors, sigma from the reference",
                                    "ideal_reference"),
                                   ("constant sigma per condition, held out", "constant"),
                                   ("today's reported sigma", "today"))]
        lines += [f"**{scanner}: {n} parameter-runs**", "",
                  table(("sigma", *(f"in {k:.0f}σ" for k in LEVELS), "beyond 3σ"), rows), ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dirs", nargs="+", metavar="DIR",
                    help="folders of bench.coverage --dump, two or more seed sets a model")
    args = ap.parse_args(argv)
    try:
        result = held_out(scored_runs([read_study(d) for d in args.dirs]))
    except ValueError as exc:
        ap.error(str(exc))
    print(report(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
