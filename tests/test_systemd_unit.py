"""The agent's systemd unit: required directives, `systemd-analyze verify`, hardening score.

These need systemd's tools (and libseccomp for the MemoryDenyWriteExecute check); without
them the tests fail, unless SELFCAL_NO_SYSTEMD=1 says the machine has no systemd.
"""

from __future__ import annotations

import ctypes.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
UNIT = ROOT / "systemd" / "selfcal-agent.service"
SYSUSERS = ROOT / "systemd" / "selfcal.sysusers.conf"
MAX_EXPOSURE = 2.0  # measured 1.6 ("OK"); raise only with a reason in the unit file


def parse_unit(text: str) -> dict[str, list[tuple[str, str]]]:
    """Sections -> (key, value) in order; repeated keys kept, comments dropped."""
    sections: dict[str, list[tuple[str, str]]] = {}
    current: list[tuple[str, str]] | None = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line[0] in "#;":
            continue
        if line.startswith("[") and line.endswith("]"):
            current = sections.setdefault(line[1:-1], [])
            continue
        assert current is not None, f"directive outside a section: {line}"
        key, sep, value = line.partition("=")
        assert sep, f"not a directive: {line}"
        current.append((key.strip(), value.strip()))
    return sections


def values(section: list[tuple[str, str]], key: str) -> list[str]:
    return [v for k, v in section if k == key]


@pytest.fixture(scope="module")
def service() -> list[tuple[str, str]]:
    return parse_unit(UNIT.read_text())["Service"]


def need_tool(name: str) -> str:
    """Path of a systemd tool; fail without it unless SELFCAL_NO_SYSTEMD=1 (then skip)."""
    path = shutil.which(name)
    if path is None:
        if os.environ.get("SELFCAL_NO_SYSTEMD") == "1":
            pytest.skip(f"{name} not installed and SELFCAL_NO_SYSTEMD=1")
        pytest.fail(f"{name} not found: install systemd, or set SELFCAL_NO_SYSTEMD=1 to skip")
    return path


REQUIRED = {
    "Type": "notify",
    "NotifyAccess": "main",
    "Restart": "on-failure",
    "ExecStart": "/opt/selfcal/venv/bin/selfcal agent --robot /etc/selfcal/robot.toml"
    " --state-dir /var/lib/selfcal",
    "User": "selfcal",
    "StateDirectory": "selfcal",
    "LogsDirectory": "selfcal",
    "ProtectSystem": "strict",
    "ProtectHome": "yes",
    "PrivateTmp": "yes",
    "NoNewPrivileges": "yes",
    "CapabilityBoundingSet": "",
    "AmbientCapabilities": "",
    "RestrictAddressFamilies": "AF_UNIX AF_INET AF_INET6 AF_CAN AF_NETLINK",
    "ProtectKernelTunables": "yes",
    "ProtectKernelModules": "yes",
    "ProtectControlGroups": "yes",
    "RestrictNamespaces": "yes",
    "LockPersonality": "yes",
    "MemoryDenyWriteExecute": "yes",
    "SystemCallArchitectures": "native",
    "RestrictRealtime": "yes",
}


@pytest.mark.parametrize("key", sorted(REQUIRED))
def test_required_directive(service: list[tuple[str, str]], key: str) -> None:
    assert values(service, key) == [REQUIRED[key]]


def test_python_unbuffered(service: list[tuple[str, str]]) -> None:
    assert "PYTHONUNBUFFERED=1" in values(service, "Environment")


def test_timeouts_and_watchdog(service: list[tuple[str, str]]) -> None:
    for key in ("WatchdogSec", "RestartSec", "TimeoutStopSec"):
        (value,) = values(service, key)
        assert re.fullmatch(r"\d+s", value), f"{key}={value}"
    assert int(values(service, "WatchdogSec")[0][:-1]) >= 10  # pings every 5 s or more often


def test_forbidden_directives(service: list[tuple[str, str]]) -> None:
    keys = {k for k, _ in service}
    assert "PrivateNetwork" not in keys  # would hide can0
    assert "Nice" not in keys  # the recorder runs at normal priority; the worker renices
    assert "DynamicUser" not in keys  # static user from the sysusers file, see README
    assert "Type=notify-reload" not in UNIT.read_text()  # systemd 253+, Debian 12 has 252


def test_sysusers_declares_the_user(service: list[tuple[str, str]]) -> None:
    entries = [line.split() for line in SYSUSERS.read_text().splitlines() if line[:1] == "u"]
    assert [e[1] for e in entries] == values(service, "User") == ["selfcal"]


def test_sysusers_file_is_valid(tmp_path: Path) -> None:
    tool = need_tool("systemd-sysusers")
    (tmp_path / "etc").mkdir()
    cmd = [tool, f"--root={tmp_path}", "--dry-run", str(SYSUSERS)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "Creating user 'selfcal'" in out, out


def runnable_copy(tmp_path: Path, unit: Path = UNIT) -> Path:
    """The unit with ExecStart on this venv's real `selfcal` (verify needs the binary).

    User=selfcal stays: verify does not resolve users, and User=nobody draws a warning.
    """
    selfcal = Path(sys.executable).parent / "selfcal"
    if not selfcal.exists():
        selfcal = Path(shutil.which("selfcal") or sys.executable)
    text = unit.read_text().replace("/opt/selfcal/venv/bin/selfcal", str(selfcal))
    assert str(selfcal) in text
    path = tmp_path / unit.name
    path.write_text(text)
    return path


def test_systemd_analyze_verify(tmp_path: Path) -> None:
    tool = need_tool("systemd-analyze")
    unit = runnable_copy(tmp_path)
    proc = subprocess.run([tool, "verify", str(unit)], capture_output=True, text=True, timeout=120)
    out = proc.stdout + proc.stderr
    print(out)
    assert proc.returncode == 0, out
    # verify exits 0 on unknown keys and bad values; it only warns, naming the file
    assert unit.name not in out, out


def test_hardening_exposure_score(tmp_path: Path) -> None:
    tool = need_tool("systemd-analyze")
    unit = runnable_copy(tmp_path)
    cmd = [tool, "security", "--offline=true", "--no-pager", str(unit)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    out = proc.stdout + proc.stderr
    print(out)
    match = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", out)
    assert match, out
    assert float(match.group(1)) <= MAX_EXPOSURE, out


# What systemd 252 installs for MemoryDenyWriteExecute=yes (seccomp, EPERM): mmap with
# PROT_WRITE|PROT_EXEC, mprotect/pkey_mprotect adding PROT_EXEC, shmat with SHM_EXEC.
MDWE_CHILD = """
import ctypes, errno, mmap, sys
lib = ctypes.CDLL(sys.argv[1])
class Cmp(ctypes.Structure):
    _fields_ = [("arg", ctypes.c_uint), ("op", ctypes.c_int),
                ("a", ctypes.c_uint64), ("b", ctypes.c_uint64)]
lib.seccomp_init.restype = ctypes.c_void_p
lib.seccomp_init.argtypes = [ctypes.c_uint32]
lib.seccomp_rule_add_array.argtypes = [
    ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int, ctypes.c_uint, ctypes.POINTER(Cmp)]
lib.seccomp_load.argtypes = [ctypes.c_void_p]
ctx = lib.seccomp_init(0x7FFF0000)  # SCMP_ACT_ALLOW
W, X = mmap.PROT_WRITE, mmap.PROT_EXEC
for name, mask in (("mmap", W | X), ("mprotect", X), ("pkey_mprotect", X), ("shmat", 0o100000)):
    nr = lib.seccomp_syscall_resolve_name(name.encode())
    rule = (Cmp * 1)(Cmp(2, 7, mask, mask))  # SCMP_CMP_MASKED_EQ on the third argument
    assert lib.seccomp_rule_add_array(ctx, 0x50000 | errno.EPERM, nr, 1, rule) == 0, name
assert lib.seccomp_load(ctx) == 0
try:
    mmap.mmap(-1, 4096, prot=mmap.PROT_READ | W | X)
    sys.exit("filter not active")
except PermissionError:
    pass

import numpy as np, scipy.optimize, nlopt, can, cantools, mcap, zenoh
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from kiss_icp.mapping import VoxelHashMap
from kiss_icp.registration import Registration
import agent.cli, agent.journal, agent.notify

a = np.random.default_rng(0).random((200, 200))
assert np.linalg.inv(a @ a.T + np.eye(200)).trace() > 0
assert abs(scipy.optimize.least_squares(lambda x: x - 3, [0.0]).x[0] - 3) < 1e-6
opt = nlopt.opt(nlopt.GN_DIRECT_L, 2)
opt.set_lower_bounds([-1, -1]); opt.set_upper_bounds([1, 1]); opt.set_maxeval(100)
opt.set_min_objective(lambda x, g: float((x ** 2).sum()))
opt.optimize([0.5, 0.5])
t = np.linspace(0, 2 * np.pi, 720)
pts = np.c_[5 * np.cos(t), 3 * np.sin(t), 0 * t]
vmap = VoxelHashMap(0.05, 30.0, 5)
vmap.add_points(pts)
pose = Registration(50, 1e-4, 1).align_points_to_map(pts + [0.02, 0, 0], vmap, np.eye(4), 0.3, 0.05)
assert abs(pose[0, 3] + 0.02) < 0.01, pose
assert ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int)(lambda v: v + 1)(41) == 42  # libffi closure
plt.plot([0, 1]); plt.savefig(sys.argv[2])
conf = zenoh.Config()
conf.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(conf)
session.put("selfcal/test/mdwe", "x")
session.close()
print("ok")
"""


def run_under_mdwe(child: str, *args: str, **env: str) -> subprocess.CompletedProcess[str]:
    """``python -c CHILD LIBSECCOMP ARGS...``: the child installs the seccomp filter of
    MemoryDenyWriteExecute=yes (its first lines, ``MDWE_CHILD``'s), then does its work."""
    libseccomp = ctypes.util.find_library("seccomp")
    if libseccomp is None:
        if os.environ.get("SELFCAL_NO_SYSTEMD") == "1":
            pytest.skip("libseccomp not installed and SELFCAL_NO_SYSTEMD=1")
        pytest.fail("libseccomp not found (Debian: libseccomp2); or set SELFCAL_NO_SYSTEMD=1")
    cmd = [sys.executable, "-c", child, libseccomp, *args]
    full_env = {**os.environ, "PYTHONPATH": str(ROOT), **env}
    return subprocess.run(cmd, env=full_env, capture_output=True, text=True, timeout=300)


def test_dependencies_work_under_memory_deny_write_execute(tmp_path: Path) -> None:
    """A dependency with a JIT would break the agent under MemoryDenyWriteExecute=yes."""
    proc = run_under_mdwe(MDWE_CHILD, str(tmp_path / "plot.png"), MPLBACKEND="Agg")
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stdout + proc.stderr
