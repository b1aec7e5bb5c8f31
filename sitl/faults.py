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

On the real ArduPlane (``autopilot="arduplane"``) the same faults are flown by ArduPlane SITL
processes (their controllers on the JSBSim airframe, ``sitl/ardupilot``) with the companions on
their SERIAL1; every interruption then goes through the proxy, whose samples of the autopilot's
GLOBAL_POSITION_INT map harness time to ArduPlane's boot clock for the scores.

``python tools/fault_campaign.py`` runs the matrix (see its ``--help``).
"""
from __future__ import annotations

import json
import math
import os
import signal
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from .fault_proxy import LinkProxy, _gpi_times_ms  # noqa: E402,F401 - the campaign's proxy (tests import it from here)

#: the small fast swarm the campaign flies (as the companion tests do): 18 m/s, R_o 400 m
BASE = {"circle": {"center_m": [0.0, 0.0], "radius_m": 400.0},
        "airframe": {"v_c_mps": 18.0, "v_min_mps": 15.0, "v_max_mps": 22.0, "omega_max_radps": 0.15, "r_uav_m": 2.0},
        "coordination": {"clearance_c": 2.0, "safety_distance_m": 10.0},
        "sim": {"t_max_s": 900}}
#: on the real ArduPlane (its controllers flying the project's JSBSim airframe): the airframe and
#: circle its harness tests fly (tests/test_ardupilot_harness.py), the same safety distance
BASE_ARDUPLANE = {"circle": {"center_m": [0.0, 0.0], "radius_m": 600.0},
                  "airframe": {"v_c_mps": 20.0, "v_min_mps": 16.0, "v_max_mps": 24.0, "omega_max_radps": 0.1,
                               "r_uav_m": 3.0},
                  "coordination": {"clearance_c": 2.0, "safety_distance_m": 10.0},
                  "sim": {"t_max_s": 900}, "mission": {"alt_m": 100.0}}
#: on ArduPlane the companions engage where the harness's takeoff and ArduPlane's own loiter left
#: each aircraft, up to ~460 m from its scenario start (measured): the starts are drawn with the
#: Assumption-1 squares this much larger, so the poses at engagement still satisfy it
START_MARGIN_ARDUPLANE_M = 250.0
#: the small matrix flown on the real ArduPlane
MATRIX_ARDUPLANE = (("none", 0.0), ("link_cut", 10.0), ("stall", 6.0), ("kill_restart", 3.0), ("peer_loss", 0.3))
AUTOPILOTS = ("imitation", "arduplane")
KINDS = ("none", "peer_loss", "latency", "link_cut", "kill_restart", "stall", "gust")
#: the default matrix: each fault and size (sim s, fractions, m/s)
MATRIX = (("none", 0.0), ("peer_loss", 0.1), ("peer_loss", 0.3), ("peer_loss", 0.5), ("latency", 0.25),
          ("latency", 0.5), ("latency", 1.0), ("link_cut", 3.0), ("link_cut", 10.0), ("link_cut", 30.0),
          ("kill_restart", 3.0), ("stall", 2.0), ("stall", 4.0), ("stall", 6.0), ("gust", 5.0))
VICTIM = 1
#: the faults that interrupt the victim's companion: it must stop commanding and re-join after
INTERRUPTIONS = ("link_cut", "kill_restart", "stall")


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
    autopilot: str = "imitation"
    converged: bool = False
    t_all_on_s: float | None = None
    min_sep_m: float = math.inf
    safety_distance_m: float = 0.0
    stop_commanding_s: float | None = None     # link cut / stall: last setpoint sent after the fault began, sim s
    stale_setpoints: int = 0                   # setpoints after the fault answering telemetry > 1 s older than its end
    rejoin_s: float | None = None              # fault end -> the companion engaged again (fresh law)
    companions_died: list = field(default_factory=list)
    error: str = ""
    wall_s: float = 0.0
    speedup_achieved: float = 0.0              # sim s per wall s over the flight (asked: the campaign's --speedup)
    a1_at_engage: bool | None = None           # Assumption 1 at the poses where the companions first engaged

    @property
    def stop_commanding_wall_s(self) -> float | None:
        """``stop_commanding_s`` in wall seconds (sim s / achieved speed-up): the companion's own
        reaction is bound by the wall clock (its loop, the machine's load), so the 1 s a real
        aircraft gives it is 1/speedup of a sim second in a SITL run faster than real time."""
        if self.stop_commanding_s is None:
            return None
        return round(self.stop_commanding_s / max(self.speedup_achieved, 1.0), 3)

    @property
    def ok(self) -> bool:
        return (self.converged and self.min_sep_m >= self.safety_distance_m and not self.error
                and self.stale_setpoints == 0 and not self.companions_died
                and (self.stop_commanding_s is None or self.stop_commanding_wall_s <= 1.0)
                and (self.kind not in INTERRUPTIONS or self.rejoin_s is not None))

    def row(self) -> dict:
        d = asdict(self)
        d["stop_commanding_wall_s"] = self.stop_commanding_wall_s
        d["ok"] = self.ok
        d["companions_died"] = " ".join(map(str, self.companions_died))
        return d


def scenario_for(seed: int, n: int, fault: Fault, autopilot: str = "imitation"):
    from companion.law.params import LawParams
    from companion.scenario import parse_scenario
    from sitl.generate import random_starts
    base = BASE_ARDUPLANE if autopilot == "arduplane" else BASE
    p = LawParams.from_dicts(base["airframe"], base["circle"], base["coordination"])
    if autopilot == "arduplane":
        wide = dict(base["airframe"], r_uav_m=base["airframe"]["r_uav_m"] + START_MARGIN_ARDUPLANE_M)
        coord = dict(base["coordination"], safety_distance_m=2 * wide["r_uav_m"])     # (generation only)
        starts = random_starts(n, LawParams.from_dicts(wide, base["circle"], coord), seed,
                               r_min_m=p.circle.radius_m + p.r_l_m + p.safety_distance_m + 50.0,
                               r_max_m=3.5 * p.circle.radius_m + 4.0 * START_MARGIN_ARDUPLANE_M)
    else:
        starts = random_starts(n, p, seed)
    d = json.loads(json.dumps(base))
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


def run_one(seed: int, fault: Fault, out_dir: str, n: int = 3, speedup: float = 8.0, settle_s: float = 20.0,
            autopilot: str = "imitation", arduplane: str | None = None) -> RunResult:
    """Fly one swarm with one fault; never raises (an error is recorded in the result).
    ``autopilot``: ``imitation`` (the JSBSim SITL) or ``arduplane`` (real ArduPlane SITL flying the
    JSBSim airframe, binary ``arduplane`` or ``$ORBIT_ARDUPLANE``)."""
    from sitl.demo import Swarm
    from companion.field.record import read_trajectory

    res = RunResult(seed, fault.kind, fault.value, fault.at_s, n, autopilot)
    out = Path(out_dir)
    wall0 = time.monotonic()
    proxy: list[LinkProxy] = []
    try:
        sc = scenario_for(seed, n, fault, autopilot)
        backend = None
        if autopilot == "arduplane":
            from sitl.ardupilot.swarm import backend_factory
            backend = backend_factory(arduplane, "jsbsim")
        res.safety_distance_m = sc.params.safety_distance_m
        radio = []
        if fault.kind == "peer_loss":
            radio = ["--loss", f"{fault.value:g}"]
        elif fault.kind == "latency":
            radio = ["--latency-ms", f"{1000.0 * fault.value / speedup:g}"]

        def via_proxy(s):
            if backend is not None:      # ArduPlane's SERIAL1 is a client of the companion's port: the proxy takes it
                proxy.append(LinkProxy(None, lambda: s.sitl.t_s, autopilot_client_port=s.sitl._companion_ports[VICTIM]))
            else:
                idx = [u.id for u in sc.uavs].index(VICTIM)
                proxy.append(LinkProxy(s.base_port + 10 * idx, lambda: s.sitl.t_s))
            return {VICTIM: proxy[0].uri}

        # on ArduPlane every interruption goes through the proxy (its clock maps harness time to the boot clock)
        proxied = INTERRUPTIONS if backend is not None else ("link_cut", "stall")
        with Swarm(sc, out, speedup=speedup, radio_args=radio, backend=backend,
                   autopilot_uri_of=via_proxy if fault.kind in proxied else None) as s:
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
                        fault.kind not in INTERRUPTIONS or (getattr(s, "_fault_cleared", False)
                                                            and rejoined(s, proxy, fault))):
                    t_all = t if t_all is None else t_all
                    if t - t_all >= settle_s:
                        break
                else:
                    t_all = None
            res.converged = t_all is not None
            res.t_all_on_s = t_all
            res.speedup_achieved = round(sitl.achieved_speedup, 2)
            if fault.kind in ("link_cut", "stall"):
                _score_commanding(res, s, fault, proxy, t_fault_end)
            if fault.kind in ("link_cut", "kill_restart", "stall") and t_fault_end is not None:
                ap = proxy[0].ap_at if proxy else (lambda x: x)    # decisions carry the autopilot's clock
                eng = [d["t"] for d in _decisions(s.log_dir(VICTIM) / "decisions.jsonl")
                       if d.get("event") == "engaged" and d.get("t") is not None]
                later = [x for x in eng if x >= ap(fault.at_s)]
                res.rejoin_s = round(later[0] - ap(t_fault_end), 2) if later else None
        rows = read_trajectory(out / "truth.csv")
        res.min_sep_m = round(min_separation_of(rows), 2)
        res.a1_at_engage = assumption1_at_engage(s, sc)
    except Exception as exc:  # noqa: BLE001 - a campaign records, it does not stop
        res.error = f"{type(exc).__name__}: {exc}"
    finally:
        for p in proxy:
            p.close()
    res.wall_s = round(time.monotonic() - wall0, 1)
    return res


def assumption1_at_engage(s, sc) -> bool | None:
    """Do the poses where the companions started their laws (the first transition after each one's
    first engagement) satisfy the paper's Assumption 1? The separation guarantee of the initial
    loiters rests on it; on ArduPlane those poses are where its takeoff left the aircraft."""
    from companion.scenario import UavStart
    from sitl.generate import satisfies_assumption1
    poses = []
    for u in sc.uavs:
        own = next((d.get("own") for d in _decisions(s.log_dir(u.id) / "decisions.jsonl")
                    if d.get("event") == "transition" and d.get("own")), None)
        if own is None:
            return None
        poses.append(UavStart(u.id, own[0], own[1], own[2]))
    return satisfies_assumption1(poses, sc.params)


def rejoined(s, proxy, fault: Fault) -> bool:
    """The victim's companion engaged (a fresh law) after the fault began: only then is its state
    its own (after a kill the SITL still shows the dead companion's last ORB_ST). Read at most
    once a wall second; True once seen."""
    if getattr(s, "_rejoined", False):
        return True
    now = time.monotonic()
    if now - getattr(s, "_rejoin_checked", 0.0) < 1.0:
        return False
    s._rejoin_checked = now
    ap = proxy[0].ap_at if proxy else (lambda x: x)
    s._rejoined = any(d.get("event") == "engaged" and d.get("t") is not None and d["t"] >= ap(fault.at_s)
                      for d in _decisions(s.log_dir(VICTIM) / "decisions.jsonl"))
    return s._rejoined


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


#: sim seconds before a fault's end from which a setpoint counts as the re-join, not as commanding
END_MARGIN_S = 0.5


def _score_commanding(res: RunResult, s, fault: Fault, proxy, t_end: float | None) -> None:
    """From the proxy on the victim's autopilot link (sim seconds): ``stop_commanding_s``, how long
    after the cut or the stall began the companion still sent setpoints (counted whether the proxy
    forwarded them or not); ``stale_setpoints``, setpoints that reached the autopilot after the fault
    ended but answer telemetry more than 1 s older than its end (a backlog replayed as commands)."""
    if not proxy:
        return
    end = math.inf if t_end is None else t_end
    sent = list(proxy[0].sent)
    # A setpoint stamped within END_MARGIN_S of the end answers the restored link's first telemetry:
    # the proxy stamps with the autopilot time it last saw, which lags (ArduPlane at 10x: a re-join
    # at once was stamped exactly at the end and scored as 10 s of commanding through a 10 s cut).
    during = [sim for sim, _, _ in sent if fault.at_s <= sim <= end - END_MARGIN_S]
    res.stop_commanding_s = round(max(during) - fault.at_s, 2) if during else 0.0
    ap_end = proxy[0].ap_at(end) if math.isfinite(end) else math.inf
    res.stale_setpoints = sum(1 for sim, tb, fwd in sent if fwd and sim > end and tb < ap_end - 1.0)
