"""The NAV350's factory settings: its ports by framing and its access passwords.

Plain constants, importable without the driver (``selfcal --help`` lists the framings).
"""

from __future__ import annotations

DEFAULT_PORTS = {"cola-a": 2111, "cola-b": 2112}
PASSWORDS = {2: 0xB21ACE26, 3: 0xF4724744}  # SOPAS maintenance, authorised client
DEFAULT_PASSWORD = PASSWORDS[3]  # for the default access level 3
