"""The engine's settings: the robot file's [calibration] options (their defaults written
once, in ``contract.sections.CalibrationSection``) and the engine's own."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from calib.crossmatch import CrossSettings
from calib.matching import MatchSettings
from calib.solve import SolveSettings
from contract.robotfile import RobotFile, calibration_overrides
from contract.sections import CalibrationSection

Progress = Callable[[str, int, int], None]
OPTIONS = CalibrationSection()


@dataclass(frozen=True)
class Settings:
    """Engine settings; the defaults are the ones measured best (see bench/)."""

    # The [calibration] options, their defaults written once (contract.sections).
    segment_length: float = OPTIONS.segment_length  # m of travel between key instants
    segment_angle: float = OPTIONS.segment_angle  # rad of rotation between key instants
    pairing: str = OPTIONS.pairing
    use_heading: bool = OPTIONS.use_heading
    deskew: bool = OPTIONS.deskew
    refine_matches: bool = OPTIONS.refine_matches  # deskew + match again with the first solution
    min_pairs: int = 10
    # "information": the refining pass's key spacing is chosen from the data among
    # calib.spacing.CANDIDATES (segment_length is the first pass's and the default);
    # "fixed": segment_length / segment_angle as given (set when a robot file gives them).
    key_selection: str = "information"
    # A first pass that a refining pass follows matches at most this many pairs, in runs
    # spread evenly (0: every pair): its solution only deskews the refining pass's scans
    # and starts its polish. The refining pass polishes the pairs it left out from the
    # first solution's odometry, without the KISS-ICP stages (calib.motions.POLISH). A
    # 20-minute log's 566 pairs took the first pass 2.5 of 6.7 s (docs/benchmarks.md).
    # Several lasers ([lasers], calib.lasers) match every pair in both passes.
    first_pass_pairs: int = 200
    gap_factor: float = 5.0  # a stream interval > this x its median period is a gap
    match: MatchSettings = field(default_factory=MatchSettings)
    solve: SolveSettings = field(default_factory=SolveSettings)
    # [lasers]: two lasers' scans of the same instant matched against each other where
    # their views overlap (calib.crossmatch); False: never
    cross_laser_matching: bool = True
    cross: CrossSettings = field(default_factory=CrossSettings)


def settings_from_table(table: dict[str, Any], base: Settings | None = None) -> Settings:
    """Settings from a ``[calibration]`` table (or command-line overrides in its keys),
    checked by the robot file's model; RobotFileError names the key."""
    return _fixed_if_given(replace(base or Settings(), **calibration_overrides(table)), table)


def settings_from_spec(spec: RobotFile, base: Settings | None = None) -> Settings:
    """Settings with a loaded robot file's validated ``[calibration]`` overrides."""
    return _fixed_if_given(replace(base or Settings(), **spec.calibration), spec.calibration)


def _fixed_if_given(settings: Settings, table: dict[str, Any]) -> Settings:
    """A key spacing given explicitly is used as given."""
    if "segment_length" in table or "segment_angle" in table:
        return replace(settings, key_selection="fixed")
    return settings
