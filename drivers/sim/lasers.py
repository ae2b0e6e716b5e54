"""Several scanners on one simulated robot: each its mount (pose), field of view, rate,
clock offset and, optionally, a blocked view (only a few beams see the room).

``corner_pair()`` is the robot of issue 23: a front 270-deg scanner at the front-left
corner looking +45 deg and a rear one at the rear-right corner looking -135 deg.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from contract.se2 import compose
from drivers.sim.scanner import ScannerModel, scan


def fov_scanner(fov_deg: float = 270.0, beams: int = 1081, rate_hz: float = 10.0,
                **changes: float) -> ScannerModel:
    """A scanner of ``fov_deg`` field of view centred on its x axis, ``beams`` beams."""
    fov = math.radians(fov_deg)
    steps = round(2 * math.pi / (fov / (beams - 1)))
    return ScannerModel(rate_hz=rate_hz, beams=beams, steps_per_rev=steps,
                        angle_min=-0.5 * (beams - 1) * 2 * math.pi / steps, **changes)


@dataclass(frozen=True)
class LaserMount:
    """One scanner on the robot: its name, nominal pose (the robot file's initial guess;
    the truth is drawn in the box around it), scanner, clock offset (its stamps minus the
    true time, s), and ``open_beams`` (> 0: only that many beams around its middle see
    the room, the rest no return: a mostly blocked view)."""

    name: str
    x: float
    y: float
    yaw: float
    scanner: ScannerModel = field(default_factory=fov_scanner)
    time_offset: float = 0.0
    open_beams: int = 0
    phase: float = 0.0  # s after the others' first scan its first is taken

    @property
    def topic(self) -> str:
        return f"/scan_{self.name}"

    @property
    def frame_id(self) -> str:
        return f"laser_{self.name}"


def corner_pair(half_length: float = 0.45, half_width: float = 0.3,
                rear_open_beams: int = 0, rear_time_offset: float = 0.0,
                ) -> tuple[LaserMount, ...]:
    """Front-left (+45 deg) and rear-right (-135 deg) 270-deg scanners; the rear one's
    clock ``rear_time_offset`` s late (the front one on the joints' clock)."""
    return (
        LaserMount("front", half_length, half_width, math.radians(45.0)),
        LaserMount("rear", -half_length, -half_width, math.radians(-135.0),
                   time_offset=rear_time_offset, open_beams=rear_open_beams, phase=0.037),
    )


LASER_BOX = {"laser_x": 0.02, "laser_y": 0.02, "laser_yaw": math.radians(2.5)}


def draw_mounts(mounts: tuple[LaserMount, ...], rng: np.random.Generator,
                fraction: tuple[float, float], estimate_time_offset: bool,
                time_offset_bound: float) -> tuple[dict, dict, dict]:
    """True, initial and bounds of every laser's ``<name>.laser_x`` ... (SI, rad)."""
    true, initial, bounds = {}, {}, {}
    for m in mounts:
        nominal = {"laser_x": m.x, "laser_y": m.y, "laser_yaw": m.yaw}
        for key, centre in nominal.items():
            delta = LASER_BOX[key] * rng.uniform(*fraction) * rng.choice((-1.0, 1.0))
            true[f"{m.name}.{key}"] = centre + delta
            initial[f"{m.name}.{key}"] = centre
            bounds[f"{m.name}.{key}"] = LASER_BOX[key]
        true[f"{m.name}.time_offset"] = m.time_offset
        initial[f"{m.name}.time_offset"] = 0.0
        bounds[f"{m.name}.time_offset"] = time_offset_bound if estimate_time_offset else 0.0
    return true, initial, bounds


@dataclass
class LaserScans:
    """One simulated laser's scans: header stamps (ns, with its clock offset), ranges."""

    mount: LaserMount
    stamps: np.ndarray
    ranges: np.ndarray


def render(
    mount: LaserMount, true: dict[str, float], robot_at: Callable[[np.ndarray], np.ndarray],
    world_at: Callable[[float], np.ndarray], end_s: float, start_ns: int,
    rng: np.random.Generator,
) -> LaserScans:
    """Every scan of ``mount`` over the drive (first beams every 1 / rate s)."""
    sc = mount.scanner
    pose = np.array([true[f"{mount.name}.{k}"] for k in ("laser_x", "laser_y", "laser_yaw")])

    def laser_at(t: np.ndarray) -> np.ndarray:
        return compose(robot_at(t), pose)

    st = np.arange(0.05 + mount.phase, end_s - 1.0 / sc.rate_hz, 1.0 / sc.rate_hz)
    ranges = np.empty((len(st), sc.beams), dtype=np.float32)
    blocked = np.ones(sc.beams, dtype=bool)
    if mount.open_beams > 0:
        mid = sc.beams // 2
        blocked[mid - mount.open_beams // 2: mid - mount.open_beams // 2 + mount.open_beams] = False
    for k, t in enumerate(st):
        ranges[k] = scan(sc, float(t), laser_at, world_at(float(t)), rng)
        if mount.open_beams > 0:
            ranges[k, blocked] = np.inf
    stamps = start_ns + np.round((st + true[f"{mount.name}.time_offset"]) * 1e9).astype(np.int64)
    return LaserScans(mount, stamps, ranges)
