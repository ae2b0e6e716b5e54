"""CAN frames in, log-contract messages out: raw frames and ``/joint_states`` samples."""

from __future__ import annotations

from collections.abc import Sequence

import can
from cantools.database import Database

from contract.messages import joint_state_message
from drivers.can.config import CanConfig
from drivers.can.decoder import FrameDecoder
from drivers.can.frames import SCHEMA as FRAME_SCHEMA
from drivers.can.frames import frame_message, stamp_ns
from drivers.can.pairing import Pairing
from drivers.source import LogMessage

JOINT_SCHEMA = "sensor_msgs/msg/JointState"


class JointStream:
    """Decode, unwrap and pair frames into JointState messages with every configured joint.

    ``names`` are the joint names in ``config.roles`` order (the robot file's ``[joints]``).
    """

    def __init__(
        self,
        config: CanConfig,
        db: Database,
        names: Sequence[str],
        joints_topic: str = "/joint_states",
        frame_id: str = "",
    ) -> None:
        if len(names) != len(config.roles):
            raise ValueError(
                f"{len(names)} joint names {list(names)} for {len(config.roles)} CAN joints "
                f"{list(config.roles)}"
            )
        self.config = config
        self.names = list(names)
        self.joints_topic = joints_topic
        self.frame_id = frame_id
        self.decoder = FrameDecoder(config, db)
        self.pairing = Pairing(config.policy, config.max_skew, config.max_age, config.roles)

    def feed(self, msg: can.Message) -> list[LogMessage]:
        """The log messages one frame gives: its raw frame, and a joint sample if one is due."""
        out: list[LogMessage] = []
        topic = self.config.frames_topic
        stamp = stamp_ns(msg.timestamp)
        if topic is not None and stamp is not None:  # unstampable: the decoder counts it
            out.append(
                LogMessage(topic, FRAME_SCHEMA, frame_message(msg, stamp, self.frame_id), stamp)
            )
        for reading in self.decoder.decode(msg):
            sample = self.pairing.offer(reading.role, reading.value, reading.stamp_ns)
            if sample is not None:
                stamp, *values = sample
                out.append(
                    LogMessage(
                        self.joints_topic,
                        JOINT_SCHEMA,
                        joint_state_message(int(stamp), self.names, [float(v) for v in values]),
                        int(stamp),
                    )
                )
        return out

    def reset(self) -> None:
        """After a gap in the frames (a reconnect): pair afresh. The wheel
        counters keep unwrapping from their last readings, so the rotation stays continuous
        over a gap in which a counter moved less than half its range (int32: any gap)."""
        self.pairing.reset()

    def stats(self) -> dict[str, int]:
        s = dict(self.decoder.counts)
        s.update(self.pairing.counts)
        s["wraps"] = self.decoder.wraps
        s.update({f"{role}_wraps": n for role, n in self.decoder.wraps_by_role().items()})
        s["bus_off_now"] = int(self.decoder.bus_off)
        s.update({f"{role}_stale": int(v) for role, v in self.pairing.stale.items()})
        return s
