"""The demo's swarm on 127.0.0.1: a SITL (the JSBSim imitation in this process, or a backend such as
real ArduPlane or PX4), the peer-radio relay (``python -m sitl.peer_radio``) and one companion per
UAV (``python -m companion.process``, real OS processes); :func:`fly` runs it until every UAV is on
the circle, and reports the minimum separation (SITL truth)."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

from companion.scenario import Scenario

from .ports import free_port_block, free_udp_port
from .scaling import swarm_dict

#: sim seconds per wall second by default: measured on a 2-core machine with 10 UAVs (COMPANION.md)
DEFAULT_SPEEDUP = 8.0


class Swarm:
    """SITL thread + relay process + one companion process per UAV; ``with Swarm(...) as s:``.

    ``companion_ids``: the UAVs that get a companion (default all); ``sitl_kwargs`` go to
    :class:`SitlServer` (params, params_by_id, wind, mode ...)."""

    def __init__(self, scenario: Scenario, out_dir: str | Path, speedup: float = DEFAULT_SPEEDUP,
                 companion_ids: list[int] | None = None, engage: bool = True, guidance: dict | None = None,
                 sitl_kwargs: dict | None = None, radio_args: list[str] | None = None,
                 autopilot_uri_of=None, sample_s: float = 0.5, backend=None):
        self.scenario = scenario
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        n = len(scenario.uavs)
        self.radio_port = free_udp_port()
        if backend is not None:
            # another SITL (sitl.ardupilot.swarm.ArduPlaneSwarm): same monitoring API, its own links
            self.base_port = None
            self.sitl = backend(scenario, self.out, speedup, sample_s)
            uris = dict(self.sitl.autopilot_uris)
        else:
            from .jsbsim.server import SitlServer
            self.base_port = free_port_block(n)
            self.sitl = SitlServer(scenario, speedup=speedup, base_port=self.base_port, out_dir=self.out,
                                   sample_s=sample_s, **(sitl_kwargs or {}))
            uris = {u.id: f"udpout:127.0.0.1:{self.base_port + 10 * i}" for i, u in enumerate(scenario.uavs)}
        if autopilot_uri_of:
            uris.update({k: v for k, v in autopilot_uri_of(self).items()})
        self.autopilot_uris = uris
        self.swarm_file = self.out / "swarm.yaml"
        self.swarm_file.write_text(yaml.safe_dump(swarm_dict(scenario, uris, f"relay:127.0.0.1:{self.radio_port}",
                                                             guidance), sort_keys=False))
        self.companion_ids = [u.id for u in scenario.uavs] if companion_ids is None else list(companion_ids)
        self.engage = engage
        self.radio_args = list(radio_args or [])
        self.procs: dict[int, subprocess.Popen] = {}
        self.radio: subprocess.Popen | None = None
        self._logs: list = []

    def log_dir(self, uav_id: int) -> Path:
        return self.out / f"uav{uav_id}"

    def start(self) -> "Swarm":
        from .procs import die_with_parent
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        rlog = open(self.out / "radio.log", "w")
        self._logs.append(rlog)
        self.radio = subprocess.Popen([sys.executable, "-m", "sitl.peer_radio", "--port", str(self.radio_port),
                                       *self.radio_args], stdout=rlog, stderr=subprocess.STDOUT, env=env,
                                      preexec_fn=die_with_parent)
        self.sitl.build()                 # binds every endpoint: the companions' first packets queue there
        for uid in self.companion_ids:
            self.start_companion(uid)
        self.wait_companions_started()
        self.sitl.start()
        return self

    def wait_companions_started(self, timeout_s: float = 20.0) -> None:
        """Until every companion has opened its logs (imports done), so none misses the start."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if all((self.log_dir(u) / "decisions.jsonl").exists() or self.procs[u].poll() is not None
                   for u in self.companion_ids):
                return
            time.sleep(0.05)

    def start_companion(self, uid: int, extra: list[str] | None = None) -> subprocess.Popen:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        d = self.log_dir(uid)
        d.mkdir(parents=True, exist_ok=True)
        f = open(d / "stderr.log", "a")
        self._logs.append(f)
        module = getattr(self.sitl, "companion_module", "companion.process")
        cmd = [sys.executable, "-m", module, "--config", str(self.swarm_file), "--id", str(uid),
               "--autopilot", self.autopilot_uris[uid], "--log-dir", str(d), *(["--engage"] if self.engage else []),
               *(extra or [])]
        from .procs import die_with_parent    # no orphan companion if the demo is killed
        p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env, preexec_fn=die_with_parent)
        self.procs[uid] = p
        return p

    def stop_companion(self, uid: int, timeout_s: float = 5.0) -> int | None:
        p = self.procs.get(uid)
        if p is None:
            return None
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(2)
        return p.returncode

    def stop(self) -> None:
        for uid in list(self.procs):
            p = self.procs[uid]
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for uid in list(self.procs):
            self.stop_companion(uid)
        try:
            self.sitl.stop()
        finally:
            if self.radio is not None and self.radio.poll() is None:
                self.radio.terminate()
                try:
                    self.radio.wait(5)
                except subprocess.TimeoutExpired:
                    self.radio.kill()
            for f in self._logs:
                f.close()

    def __enter__(self) -> "Swarm":
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc) -> None:
        self.stop()

    # ------------------------------------------------------------------ monitoring
    def states(self) -> dict[int, str]:
        return {v.uav_id: v.truth.companion_state for v in self.sitl.vehicles}

    def min_separation(self) -> tuple[float, tuple[int, int]]:
        tr = [v.truth for v in self.sitl.vehicles]
        best, pair = math.inf, (0, 0)
        for i in range(len(tr)):
            for j in range(i + 1, len(tr)):
                d = math.hypot(tr[i].x_m - tr[j].x_m, tr[i].y_m - tr[j].y_m)
                if d < best:
                    best, pair = d, (tr[i].uav_id, tr[j].uav_id)
        return best, pair

    def dead_companions(self) -> list[int]:
        return [uid for uid, p in self.procs.items() if p.poll() is not None]


def command_bound_violations(swarm: Swarm) -> tuple[int, int]:
    """(commands outside [v_min, v_max] x [-omega_max, omega_max], commands) over every companion's
    inputs.jsonl: what the law asked for, the quantity the paper bounds."""
    import json
    a = swarm.scenario.params.airframe
    bad = total = 0
    for uid in swarm.companion_ids:
        p = swarm.log_dir(uid) / "inputs.jsonl"
        if not p.exists():
            continue
        for line in p.read_text().splitlines():
            if '"cmd"' not in line:
                continue
            _, v, w = json.loads(line)["cmd"]
            total += 1
            if v < a.v_min_mps - 1e-6 or v > a.v_max_mps + 1e-6 or abs(w) > a.omega_max_radps + 1e-6:
                bad += 1
    return bad, total


def fly(swarm: Swarm, t_max_s: float, settle_s: float | None, progress=None, poll_s: float = 0.25) -> dict:
    """Run until every UAV is ON_CIRCLE for ``settle_s`` (sim), ``t_max_s`` (sim), or a companion dies.
    Returns {"t_end_s", "min_sep_m", "min_sep_pair", "min_sep_t_s", "wall_s", "dead"}."""
    sitl = swarm.sitl
    wall0 = time.monotonic()
    best = (math.inf, (0, 0), 0.0)
    t_all = None
    dead: list[int] = []
    while True:
        time.sleep(poll_s)
        t = sitl.t_s
        d, pair = swarm.min_separation()
        if d < best[0]:
            best = (d, pair, t)
        st = swarm.states()
        if all(s == "ON_CIRCLE" for s in st.values()):
            t_all = t if t_all is None else t_all
        else:
            t_all = None
        if progress:
            progress(t, st, best)
        dead = swarm.dead_companions()
        if dead or sitl.error is not None or (sitl._thread is not None and not sitl._thread.is_alive()):
            break
        if t >= t_max_s or (t_all is not None and settle_s is not None and t - t_all >= settle_s):
            break
    return {"t_end_s": sitl.t_s, "min_sep_m": best[0], "min_sep_pair": best[1], "min_sep_t_s": best[2],
            "wall_s": time.monotonic() - wall0, "dead": dead}
