"""NAV350 telegrams written out byte by byte from the device's telegram listing (SICK's
NAV350 telegram listing, CoLa-A and CoLa-B), not by the project's writer: what a device
sends and expects. CoLa-B lengths and XOR checksums were worked out
with plain ``len`` and ``functools.reduce`` (the tests check them again the same way)."""

from __future__ import annotations

STX, ETX = b"\x02", b"\x03"
MAGIC = bytes.fromhex("02020202")

# ---------------------------------------------------------------- log in (start-up step 1)

LOGIN_A = STX + b"sMN SetAccessMode 3 F4724744" + ETX
LOGIN_OK_A = STX + b"sAN SetAccessMode 1" + ETX
LOGIN_REFUSED_A = STX + b"sAN SetAccessMode 0" + ETX
LOGIN_WRONG_A = STX + b"sMN SetAccessMode 3 0" + ETX  # a wrong password (0)

LOGIN_B_PAYLOAD = b"sMN SetAccessMode " + bytes.fromhex("03 F4724744")  # u8 level, u32 pw
LOGIN_B = MAGIC + bytes.fromhex("00000017") + LOGIN_B_PAYLOAD + bytes.fromhex("B3")
LOGIN_WRONG_B_PAYLOAD = b"sMN SetAccessMode " + bytes.fromhex("03 00000000")
LOGIN_WRONG_B = MAGIC + bytes.fromhex("00000017") + LOGIN_WRONG_B_PAYLOAD + bytes.fromhex("36")
LOGIN_OK_B_PAYLOAD = b"sAN SetAccessMode " + bytes.fromhex("01")
LOGIN_OK_B = MAGIC + bytes.fromhex("00000013") + LOGIN_OK_B_PAYLOAD + bytes.fromhex("38")
LOGIN_REFUSED_B_PAYLOAD = b"sAN SetAccessMode " + bytes.fromhex("00")
LOGIN_REFUSED_B = MAGIC + bytes.fromhex("00000013") + LOGIN_REFUSED_B_PAYLOAD + b"\x39"

# ---------------------------------------------------------------- sFA 1 (access denied)

SFA_A = STX + b"sFA 1" + ETX
SFA_B_PAYLOAD = b"sFA " + bytes.fromhex("0001")  # u16 code
SFA_B = MAGIC + bytes.fromhex("00000006") + SFA_B_PAYLOAD + bytes.fromhex("55")

# ---------------------------------------------------------------- sAN mNPOSGetData
# version 1, errorCode 0, wait 1, mask 2; pose valid: x -1000 mm, y 2500 mm, phi 90000
# mdeg, opt valid: outputMode 0, timestamp 123456 ms, meanDev 5, navMode 1 (continuous),
# infoState 0, nUsedRefl 3; no reflectors (lmValid 0); one channel DIST1: scale 1.0,
# offset 0.0, startAngle 0, angleRes 250 mdeg, timestampStart 123400 ms, 3 values 1000 mm,
# 0 (no return), 65535 mm; no remission (rssiValid 0).

POSE_DATA_A = (
    STX
    + b"sAN mNPOSGetData"
    + b" 1 0 1 2"  # version, errorCode, wait, mask
    + b" 1 FFFFFC18 9C4 15F90"  # poseValid, x, y, phi
    + b" 1 0 1E240 5 1 0 3"  # optValid, outputMode, timestamp, meanDev, navMode, info, nRefl
    + b" 0"  # lmValid
    + b" 1 DIST1 3F800000 00000000"  # nChannels, name, scaleFactor, scaleOffset
    + b" 0 FA 1E208 3 3E8 0 FFFF"  # startAngle, angleRes, timestampStart, n, values
    + b" 0"  # rssiValid
    + ETX
)

POSE_DATA_B_PAYLOAD = b"sAN mNPOSGetData " + bytes.fromhex(
    "0001 00 01 02"  # version u16, errorCode u8, wait u8, mask u8
    "0001 FFFFFC18 000009C4 00015F90"  # poseValid u16, x i32, y i32, phi u32
    "0001 00 0001E240 00000005 01 00000000 03"  # optValid, outputMode u8,
    # timestamp u32, meanDev i32, navMode u8, infoState u32, nUsedRefl u8
    "0000"  # lmValid u16
    "0001 4449535431 3F800000 00000000"  # nChannels u16, "DIST1", scale, offset f32
    "00000000 00FA 0001E208 0003"  # startAngle i32, angleRes u16, tsStart u32, n u16
    "000003E8 00000000 0000FFFF"  # values u32
    "0000"  # rssiValid u16
)
POSE_DATA_B = MAGIC + bytes.fromhex("00000060") + POSE_DATA_B_PAYLOAD + bytes.fromhex("48")
