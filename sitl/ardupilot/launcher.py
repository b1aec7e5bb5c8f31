"""Real ArduPlane SITL processes: find the binary, pick free ports, start, stop (never an orphan).

One ``arduplane`` process per aircraft, each in its own working folder (it writes ``eeprom.bin``
there), started with ``--wipe -I N --sysid ID --home lat,lon,alt,yaw``. ``-I N`` moves every port
of the instance by ``10 N``; ``N = base + i`` for aircraft ``i``, where ``base`` is a block of
instance numbers whose ports are all free right now (so tests and demos running side by side do
not collide) and locked by this process (a lock file per instance number in the temp folder).

Stopping: SIGTERM, a grace period, SIGKILL (``arduplane`` sometimes ignores SIGTERM when its
physics is gone). Every child also gets ``PR_SET_PDEATHSIG = SIGKILL`` (Linux): if the harness
dies, even by ``kill -9``, the kernel kills its ``arduplane`` children. ``atexit`` stops whatever
is still running at a normal exit.
"""
from __future__ import annotations

import atexit
import fcntl
import os
import random
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from companion.law.params import ConfigError

from ..procs import die_with_parent  # noqa: F401 - re-exported: the launchers' preexec_fn

ENV_VAR = "ORBIT_ARDUPLANE"
#: instance numbers we choose from: ports 5760+10N (TCP) stay below 9002 (the JSON port of N=0)
#: and 9002+10N (UDP) below 11500; arduplane keeps N in 8 bits (-I 258 runs as 2)
INSTANCE_MIN, INSTANCE_MAX = 30, 250

_live: set["ArduPlaneProcess"] = set()


def resolve_binary(path: str | None, field: str = "--arduplane") -> Path:
    """The arduplane binary from ``path`` or ``$ORBIT_ARDUPLANE``; :class:`ConfigError` (one line:
    the field and the fix) when it is unset, missing, not executable or not a working arduplane."""
    fix_build = "build it with ./waf configure --board sitl && ./waf plane (build/sitl/bin/arduplane)"
    src = field if path else ENV_VAR
    text = path or os.environ.get(ENV_VAR)
    if not text:
        raise ConfigError(field, f"no ArduPlane SITL binary given and ${ENV_VAR} is unset",
                          f"pass --arduplane PATH or export {ENV_VAR}=PATH; {fix_build}")
    p = Path(text).expanduser()
    if not p.exists():
        raise ConfigError(src, f"{text}: no such file", f"give the path of an arduplane SITL binary; {fix_build}")
    if not p.is_file() or not os.access(p, os.X_OK):
        raise ConfigError(src, f"{text}: not an executable file", f"chmod +x it or give the arduplane binary itself")
    check_binary(p, src)
    return p.resolve()


_checked: dict[str, bool] = {}


def check_binary(p: Path, field: str) -> None:
    """Run ``arduplane --help`` once: an ArduPilot SITL binary lists ``--model`` and ``--instance``."""
    key = str(p.resolve())
    if _checked.get(key):
        return
    try:
        r = subprocess.run([str(p), "--help"], capture_output=True, timeout=10, stdin=subprocess.DEVNULL,
                           preexec_fn=die_with_parent)
        out = (r.stdout + r.stderr).decode("utf-8", "replace")
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise ConfigError(field, f"{p}: cannot run it ({exc.__class__.__name__}: {exc})",
                          "give an arduplane built with --board sitl for this machine") from None
    if "--model" not in out or "--instance" not in out:
        raise ConfigError(field, f"{p}: not an ArduPilot SITL binary (its --help lists no --model/--instance)",
                          "give build/sitl/bin/arduplane from ./waf configure --board sitl && ./waf plane")
    _checked[key] = True


def default_plane_parm(binary: Path) -> Path | None:
    """ArduPilot's ``plane.parm`` for its builtin ``plane`` model, if it lies next to the binary."""
    for c in (binary.parent / "plane.parm", binary.parent.parent / "plane.parm"):
        if c.is_file():
            return c
    return None


# ----------------------------------------------------------------------------- ports

def instance_ports(n: int) -> tuple[list[int], list[int]]:
    """(TCP ports, UDP ports) instance ``n`` binds: SERIAL0..2, RC in, JSON physics (both ways)."""
    return [5760 + 10 * n, 5762 + 10 * n, 5763 + 10 * n], [5501 + 10 * n, 9002 + 10 * n, 9003 + 10 * n]


def _port_free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


class InstanceBlock:
    """Instance numbers ``base .. base+n-1`` whose ports are free, held by lock files until released."""

    def __init__(self, n: int, rng: random.Random | None = None):
        rng = rng or random.Random(os.getpid() ^ time.time_ns())
        self.n = n
        self._locks: list = []
        lockdir = Path(tempfile.gettempdir()) / "orbit-arduplane-locks"
        lockdir.mkdir(exist_ok=True)
        for _ in range(300):
            base = rng.randrange(INSTANCE_MIN, INSTANCE_MAX - n)
            locks = []
            ok = True
            for k in range(base, base + n):
                f = open(lockdir / f"I{k}.lock", "w")
                try:
                    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    f.close()
                    ok = False
                    break
                locks.append(f)
                tcp, udp = instance_ports(k)
                if not all(_port_free(p, socket.SOCK_STREAM) for p in tcp) or \
                        not all(_port_free(p, socket.SOCK_DGRAM) for p in udp):
                    ok = False
                    break
            if ok:
                self.base = base
                self._locks = locks
                return
            for f in locks:
                f.close()
        raise RuntimeError(f"no free block of {n} ArduPilot SITL instance numbers")

    def release(self) -> None:
        for f in self._locks:
            f.close()
        self._locks = []


# ----------------------------------------------------------------------------- process

@dataclass
class InstanceSpec:
    uav_id: int
    instance: int           # -I
    sysid: int
    home: tuple[float, float, float, float]   # lat, lon, alt AMSL, yaw deg clockwise from North
    workdir: Path
    model: str              # "plane" or "JSON:127.0.0.1"
    defaults: list[Path]
    speedup: float
    serial1: str | None = None   # e.g. udpclient:127.0.0.1:PORT (the companion's link)

    @property
    def mavlink_tcp_port(self) -> int:
        return 5760 + 10 * self.instance

    @property
    def json_port(self) -> int:
        return 9002 + 10 * self.instance


class ArduPlaneProcess:
    """One running ``arduplane``. ``start()``, ``stop()``; ``alive``."""

    def __init__(self, binary: Path, spec: InstanceSpec):
        self.binary = binary
        self.spec = spec
        self.proc: subprocess.Popen | None = None
        self._log = None

    def command(self) -> list[str]:
        s = self.spec
        lat, lon, alt, yaw = s.home
        cmd = [str(self.binary), "--wipe", "-I", str(s.instance), "--model", s.model, "--speedup", f"{s.speedup:g}",
               "--home", f"{lat:.8f},{lon:.8f},{alt:.2f},{yaw % 360.0:.1f}", "--sysid", str(s.sysid)]
        if s.defaults:
            cmd += ["--defaults", ",".join(str(p) for p in s.defaults)]
        if s.serial1:
            cmd += ["--serial1", s.serial1]
        return cmd

    def start(self) -> "ArduPlaneProcess":
        s = self.spec
        if s.workdir.exists():
            shutil.rmtree(s.workdir)
        s.workdir.mkdir(parents=True)
        self._log = open(s.workdir / "arduplane.log", "wb")
        self.proc = subprocess.Popen(self.command(), cwd=s.workdir, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, preexec_fn=die_with_parent)
        _live.add(self)
        return self

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def log_tail(self, n: int = 5) -> str:
        try:
            lines = (self.spec.workdir / "arduplane.log").read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return " | ".join(lines[-n:])

    def stop(self, grace_s: float = 3.0) -> int | None:
        p = self.proc
        if p is not None and p.poll() is None:
            try:
                p.send_signal(signal.SIGTERM)
                p.wait(grace_s)
            except subprocess.TimeoutExpired:
                p.kill()
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    pass
        if self._log is not None:
            self._log.close()
            self._log = None
        _live.discard(self)
        return None if p is None else p.returncode


def stop_all(procs, grace_s: float = 3.0) -> None:
    """SIGTERM every one, then wait for each (SIGKILL after the grace period)."""
    for a in procs:
        if a.alive:
            try:
                a.proc.send_signal(signal.SIGTERM)
            except OSError:
                pass
    end = time.monotonic() + grace_s
    for a in procs:
        a.stop(max(0.1, end - time.monotonic()))


@atexit.register
def _stop_live() -> None:
    stop_all(list(_live), 1.0)
