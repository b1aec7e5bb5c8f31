"""Fault campaign: seeded swarms x faults flown on the JSBSim SITL with real companion processes.

Each run flies a random Assumption-1 swarm (``sitl.generate``) with one fault injected at a seeded
sim time, and is scored on what the safety promise says: every UAV on the circle in the end, no
pair closer than the safety distance (SITL truth, every sample), commanding stops within 1 s of a
link cut or a stall (no stale setpoint reaches the autopilot afterwards), and the companion re-joins
(engages a fresh law) after the fault. Durations are **sim seconds** (the SITL runs ``speedup``
times real time: a 1 s peer latency is ``1000 / speedup`` ms in the relay), except a stall, which is
a real-time event of the companion process: ``stall`` sizes are wall seconds of SIGSTOP.

Faults (``Fault.kind``, ``Fault.value``):

- ``none``: the baseline.
- ``peer_loss`` (fraction 0..1) and ``latency`` (s): the peer relay drops / delays every delivery.
- ``link_cut`` (s): the autopilot link of UAV 1 is silent both ways for that long (UDP proxy).
- ``kill_restart`` (s): ``kill -9`` of UAV 1's companion, restarted that long after.
- ``stall`` (wall s): SIGSTOP of UAV 1's companion for that long, then SIGCONT.
- ``gust`` (m/s): the whole run in that wind with Dryden turbulence severity 3.

``python tools/fault_campaign.py`` runs the matrix (see its ``--help``).
"""
from __future__ import annotations

import json
import math
import os
import selectors
import signal
import socket
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

#: the small fast swarm the campaign flies (as the companion tests do): 18 m/s, R_o 400 m
BASE = {"circle": {"center_m": [0.0, 0.0], "radius_m": 400.0},
        "airframe": {"v_c_mps": 18.0, "v_min_mps": 15.0, "v_max_mps": 22.0, "omega_max_radps": 0.15, "r_uav_m": 2.0},
        "coordination": {"clearance_c": 2.0, "safety_distance_m": 10.0},
        "sim": {"t_max_s": 900}}
KINDS = ("none", "peer_loss", "latency", "link_cut", "kill_restart", "stall", "gust")
#: the default matrix: each fault and size (sim s, fractions, m/s)
MATRIX = (("none", 0.0), ("peer_loss", 0.1), ("peer_loss", 0.3), ("peer_loss", 0.5), ("latency", 0.25),
          ("latency", 0.5), ("latency", 1.0), ("link_cut", 3.0), ("link_cut", 10.0), ("link_cut", 30.0),
          ("kill_restart", 3.0), ("stall", 2.0), ("stall", 4.0), ("stall", 6.0), ("gust", 5.0))
VICTIM = 1


@dataclass(frozen=True)
class Fault:
    kind: str
    value: float = 0.0
    at_s: float = 60.0      # sim time of the injection


@dataclass
class RunResult:
    seed: int
    kind: str
    value: float
    at_s: float
    n: int
    converged: bool = False
    t_all_on_s: float | None = None
    min_sep_m: float = math.inf
    safety_distance_m: float = 0.0
    stop_commanding_s: float | None = None     # link cut / stall: last fresh setpoint after the fault, s
    stale_setpoints: int = 0                   # setpoints that reached the autopilot more than 1 s late
    rejoin_s: float | None = None              # fault end -> the companion engaged again (fresh law)
    companions_died: list = field(default_factory=list)
    error: str = ""
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return (self.converged and self.min_sep_m >= self.safety_distance_m and not self.error
                and self.stale_setpoints == 0 and not self.companions_died
                and (self.stop_commanding_s is None or self.stop_commanding_s <= 1.0))

    def row(self) -> dict:
        d = asdict(self)
        d["ok"] = self.ok
        d["companions_died"] = " ".join(map(str, self.companions_died))
        return d


class LinkProxy:
    """UDP proxy companion <-> SITL for one aircraft. ``up`` False silences both directions.
    Records ``(sim time, time_boot_ms s)`` of every SET_ATTITUDE_TARGET that reaches the SITL."""

    def __init__(self, sitl_port: int, sim_time):
        from pymavlink.dialects.v20 import ardupilotmega as mav
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.dest = ("127.0.0.1", sitl_port)
        self.sim_time = sim_time
        self.client = None
        self.up = True          # both directions
        self.downlink = True    # autopilot -> companion only
        self.setpoints: list[tuple[float, float]] = []
        self._mav = mav
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self):
        sel = selectors.DefaultSelector()
        sel.register(self.front, selectors.EVENT_READ, "f")
        sel.register(self.back, selectors.EVENT_READ, "b")
        while not self._stop.is_set():
            for key, _ in sel.select(0.05):
                try:
                    data, addr = key.fileobj.recvfrom(65535)
                except OSError:
                    continue
                if not self.up:
                    continue
                if key.data == "f":
                    self.client = addr
                    parser = self._mav.MAVLink(None)        # one parse per datagram
                    try:
                        msgs = parser.parse_buffer(data) or []
                    except Exception:  # noqa: BLE001 - the proxy only observes
                        msgs = []
                    for m in msgs:
                        if m.get_type() == "SET_ATTITUDE_TARGET":
                            self.setpoints.append((self.sim_time(), m.time_boot_ms / 1000.0))
                    self.back.sendto(data, self.dest)
                elif self.downlink and self.client:
                    self.front.sendto(data, self.client)

    def close(self):
        self._stop.set()
        self._th.join(2)
        self.front.close()
        self.back.close()


def scenario_for(seed: int, n: int, fault: Fault):
    from companion.params import LawParams
    from companion.scenario import parse_scenario
    from sitl.generate import random_starts
    p = LawParams.from_dicts(BASE["airframe"], BASE["circle"], BASE["coordination"])
    starts = random_starts(n, p, seed)
    d = json.loads(json.dumps(BASE))
    d["name"] = f"fault-{fault.kind}-{fault.value:g}-s{seed}"
    d["uavs"] = [{"id": u.id, "x_m": u.x_m, "y_m": u.y_m, "theta_deg": math.degrees(u.theta_rad)} for u in starts]
    if fault.kind == "gust":
        d["wind"] = {"speed_mps": fault.value, "from_deg": (seed * 37) % 360, "turbulence": 3, "seed": seed}
    return parse_scenario(d, d["name"])


def _decisions(path: Path) -> list[dict]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text(errors="replace").splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            pass
    return out


def min_separation_of(rows) -> float:
    """Smallest pairwise distance over every truth sample (t, id, x, y, ...)."""
    by_t: dict[float, list] = {}
    for r in rows:
        by_t.setdefault(r[0], []).append((r[2], r[3]))
    best = math.inf
    for pts in by_t.values():
        for i in range(len(pts)):
            for j in range(i + 1, len(pts)):
                best = min(best, math.hypot(pts[i][0] - pts[j][0], pts[i][1] - pts[j][1]))
    return best


def run_one(seed: int, fault: Fault, out_dir: str, n: int = 3, speedup: float = 8.0, settle_s: float = 20.0) -> RunResult:
    """Fly one swarm with one fault; never raises (an error is recorded in the result)."""
    from sitl.demo import Swarm
    from companion.field.record import read_trajectory

    res = RunResult(seed, fault.kind, fault.value, fault.at_s, n)
    out = Path(out_dir)
    wall0 = time.monotonic()
    proxy: list[LinkProxy] = []
    try:
        sc = scenario_for(seed, n, fault)
        res.safety_distance_m = sc.params.safety_distance_m
        radio = []
        if fault.kind == "peer_loss":
            radio = ["--loss", f"{fault.value:g}"]
        elif fault.kind == "latency":
            radio = ["--latency-ms", f"{1000.0 * fault.value / speedup:g}"]

        def via_proxy(s):
            idx = [u.id for u in sc.uavs].index(VICTIM)
            proxy.append(LinkProxy(s.base_port + 10 * idx, lambda: s.sitl.t_s))
            return {VICTIM: f"udpout:127.0.0.1:{proxy[0].port}"}

        with Swarm(sc, out, speedup=speedup, radio_args=radio,
                   autopilot_uri_of=via_proxy if fault.kind == "link_cut" else None) as s:
            sitl = s.sitl
            t_fault_end = None
            injected = False
            t_all = None
            while sitl.t_s < sc.sim.t_max_s:
                time.sleep(0.02)
                t = sitl.t_s
                if sitl.error is not None:
                    res.error = f"sitl: {sitl.error}"
                    break
                if not injected and t >= fault.at_s:
                    injected = True
                    t_fault_end = _inject(s, fault, proxy, speedup)
                if injected and fault.kind in ("link_cut", "kill_restart", "stall") and t_fault_end is not None \
                        and t >= t_fault_end and not getattr(s, "_fault_cleared", False):
                    _clear(s, fault, proxy)
                    s._fault_cleared = True
                dead = [u for u in s.dead_companions() if not (fault.kind == "kill_restart" and u == VICTIM
                                                                and not getattr(s, "_fault_cleared", False))]
                if dead:
                    res.companions_died = dead
                    break
                st = s.states()
                if injected and all(v == "ON_CIRCLE" for v in st.values()) and (
                        fault.kind not in ("link_cut", "kill_restart", "stall") or getattr(s, "_fault_cleared", False)):
                    t_all = t if t_all is None else t_all
                    if t - t_all >= settle_s:
                        break
                else:
                    t_all = None
            res.converged = t_all is not None
            res.t_all_on_s = t_all
            if fault.kind in ("link_cut", "stall"):
                _score_commanding(res, s, fault, proxy, t_fault_end)
            if fault.kind in ("link_cut", "kill_restart", "stall") and t_fault_end is not None:
                eng = [d["t"] for d in _decisions(s.log_dir(VICTIM) / "decisions.jsonl")
                       if d.get("event") == "engaged" and d.get("t") is not None]
                later = [x for x in eng if x >= fault.at_s]
                res.rejoin_s = round(later[0] - t_fault_end, 2) if later else None
        rows = read_trajectory(out / "truth.csv")
        res.min_sep_m = round(min_separation_of(rows), 2)
    except Exception as exc:  # noqa: BLE001 - a campaign records, it does not stop
        res.error = f"{type(exc).__name__}: {exc}"
    finally:
        for p in proxy:
            p.close()
    res.wall_s = round(time.monotonic() - wall0, 1)
    return res


def _inject(s, fault: Fault, proxy, speedup: float) -> float | None:
    """Start the fault; returns the sim time at which it ends (None: lasts the whole run)."""
    t = s.sitl.t_s
    if fault.kind == "link_cut":
        proxy[0].up = False
        return t + fault.value
    if fault.kind == "kill_restart":
        p = s.procs[VICTIM]
        p.send_signal(signal.SIGKILL)
        p.wait(5)
        return t + fault.value
    if fault.kind == "stall":
        # a process stall is a real-time event: ``value`` wall seconds (``value * speedup`` of sim time),
        # which the companion must detect on its own wall clock
        s.procs[VICTIM].send_signal(signal.SIGSTOP)
        s._stall_t0 = t
        return t + fault.value * speedup
    return None


def _clear(s, fault: Fault, proxy) -> None:
    if fault.kind == "link_cut":
        proxy[0].up = True
    elif fault.kind == "kill_restart":
        s.start_companion(VICTIM)
    elif fault.kind == "stall":
        s._stall_wall_end = time.time()
        s.procs[VICTIM].send_signal(signal.SIGCONT)


def _score_commanding(res: RunResult, s, fault: Fault, proxy, t_end: float | None) -> None:
    """After a link cut: how long setpoints still reached the autopilot. After a stall: how many
    stale setpoints (older than 1 s of autopilot time when they arrived) the backlog delivered."""
    if fault.kind == "link_cut" and proxy:
        after = [sim for sim, _ in proxy[0].setpoints if fault.at_s <= sim <= (t_end or math.inf)]
        res.stop_commanding_s = round(max(after) - fault.at_s, 2) if after else 0.0
    if fault.kind == "stall":
        from pymavlink import mavutil
        tlog = s.log_dir(VICTIM) / "autopilot.tlog"
        # the companion's tlog (wall timestamps): setpoints sent after SIGCONT that carry an autopilot
        # time more than 1 s before the resume are the backlog replayed as commands
        stale = 0
        try:
            log = mavutil.mavlink_connection(str(tlog))
            t_cont = t_end or math.inf
            while True:
                m = log.recv_match(type="SET_ATTITUDE_TARGET")
                if m is None:
                    break
                if m.get_srcComponent() != 191:
                    continue
                ts = getattr(m, "_timestamp", None)
                tb = m.time_boot_ms / 1000.0
                if fault.at_s <= tb < t_cont - 1.0 and ts is not None and ts > getattr(s, "_stall_wall_end", math.inf):
                    stale += 1
        except Exception:  # noqa: BLE001
            pass
        res.stale_setpoints = stale
        res.stop_commanding_s = 0.0
