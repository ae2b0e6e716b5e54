"""CAN driver: python-can frames decoded with cantools into the log contract's joints.

``source.CanJointSource`` / ``source.source_from_robot`` are the driver; ``fake``,
``socketcand`` and ``replay`` are the fakes and recorded-log tools for tests and demos.
"""

from drivers.can.config import REFERENCE_DBC, CanConfig, CanConfigError, parse_can_section

__all__ = ["REFERENCE_DBC", "CanConfig", "CanConfigError", "parse_can_section"]
