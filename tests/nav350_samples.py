"""An mNPOSGetData answer with every part filled, for the telegram and fuzz tests."""

from __future__ import annotations

import numpy as np

from drivers.nav350.telegrams import Channel, Pose, PoseData, PoseOpt, Reflector, ReflectorOpt


def pose_data(beams: int = 1440, seed: int = 1) -> PoseData:
    """A pose with its options, two reflectors (one without Cartesian coordinates), and
    ``beams`` random distances and remissions (seeded)."""
    rng = np.random.default_rng(seed)
    ranges = rng.integers(0, 80000, beams).astype(np.uint32)
    rssi = rng.integers(0, 65535, beams).astype(np.uint32)
    return PoseData(
        version=1,
        error_code=0,
        wait=1,
        mask=2,
        pose=Pose(-1000, 25000, 359999, PoseOpt(0, 0xFFFFFF00, -3, 1, 7, 4)),
        reflector_filter=1,
        reflectors=[
            Reflector(cart=(-5, 7), polar=(1200, 90000), opt=ReflectorOpt(*range(11))),
            Reflector(polar=(3000, 0)),
        ],
        channels=[Channel("DIST1", 0, 250, 123456, ranges)],
        remission=Channel("RSSI1", 0, 250, 123456, rssi),
    )
