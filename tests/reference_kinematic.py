"""The kinematic simulator as it is on main without the speed-ups (main a331ccb, then 39901c4's
pair distances), kept verbatim as the reference the optimised ``sitl.kinematic.simulate`` must match
bit for bit (tests/test_sim_identity.py). It measures every pair every step, records every sample
and builds every peer message.

Original docstring: Kinematic swarm simulator: N unicycles of the paper's eq. (1), each flying its own law instance.

Fixed step ``dt``; every UAV's command is saturated to the airframe's bounds, then integrated
exactly over the step (a circular arc for constant ``(v, omega)``). Each step every law sees the
peers' states of the step's start (what their peer messages would carry), filtered by its own
detection range inside the law. Deterministic for a given scenario.
"""
from __future__ import annotations

import math
from typing import Callable


from companion.law import CoordinationLaw
from companion.scenario import Scenario
from companion.law.types import Mode, OwnState, PeerState


from sitl.kinematic import SimResult, Transition


def simulate(scenario: Scenario, sample_s: float | None = None,
             progress: Callable[[float, int], None] | None = None,
             dt_s: float | None = None, t_max_s: float | None = None) -> SimResult:
    """Fly the scenario; ``progress(t_s, n_on_circle)`` is called about once per simulated 10 s."""
    p = scenario.params
    a = p.airframe
    dt = dt_s or scenario.sim.dt_s
    t_max = t_max_s or scenario.sim.t_max_s
    sample = sample_s or scenario.sim.sample_s
    settle = scenario.sim.settle_s
    cx, cy = p.circle.center_m
    n = len(scenario.uavs)
    ids = [u.id for u in scenario.uavs]
    xs = [u.x_m - cx for u in scenario.uavs]
    ys = [u.y_m - cy for u in scenario.uavs]
    ths = [u.theta_rad for u in scenario.uavs]
    vs = [a.v_c_mps] * n
    laws = [CoordinationLaw(u.id, p) for u in scenario.uavs]
    cmds = [None] * n
    modes = [Mode.INITIAL_LOITER] * n
    res = SimResult(scenario)
    s_safe = p.safety_distance_m
    eps = 1e-9
    sample_every = max(1, int(round(sample / dt)))
    progress_every = max(1, int(round(10.0 / dt)))
    all_on_since = None
    if n > 40:
        import numpy as np   # only big swarms need it (importing it costs 0.1 s of a 1 s run)
        iu = np.triu_indices(n, 1)
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    step = 0
    t = 0.0
    peers: list[PeerState] = []
    while True:
        t = step * dt
        # --- guidance: every law on the state of the step's start
        for i in range(n):
            c = laws[i].update(OwnState(xs[i], ys[i], ths[i], vs[i]), peers, t)
            cmds[i] = c
            if c.transitioned:
                res.transitions.append(Transition(t, ids[i], c.mode.name, c.reason))
            modes[i] = c.mode
        # --- separation of this step's positions
        if 1 < n <= 40:   # small swarms: plain loops beat numpy's per-call overhead (the paper's 10: 2.5x)
            best, bi, bj = math.inf, 0, 1
            for i, j in pairs:
                dx, dy = xs[i] - xs[j], ys[i] - ys[j]
                d2 = dx * dx + dy * dy
                if d2 < best:
                    best, bi, bj = d2, i, j
            dmin = math.sqrt(best)
            if dmin < res.min_sep_m:
                res.min_sep_m, res.min_sep_t_s = dmin, t
                res.min_sep_pair = (ids[bi], ids[bj])
            if dmin < s_safe:
                res.violation_steps += 1
        elif n > 1:
            X = np.array(xs)
            Y = np.array(ys)
            d = np.hypot(X[:, None] - X[None, :], Y[:, None] - Y[None, :])[iu]
            k = int(np.argmin(d))
            dmin = float(d[k])
            if dmin < res.min_sep_m:
                res.min_sep_m, res.min_sep_t_s = dmin, t
                res.min_sep_pair = (ids[iu[0][k]], ids[iu[1][k]])
            if dmin < s_safe:
                res.violation_steps += 1
        else:
            dmin = math.inf
        if step % sample_every == 0:
            for i in range(n):
                c = cmds[i]
                res.rows.append((t, ids[i], xs[i], ys[i], ths[i], c.v_mps, c.omega_radps, c.mode.name))
            res.separation.append((t, dmin))
        if progress is not None and step % progress_every == 0:
            progress(t, sum(1 for mo in modes if mo is Mode.ON_CIRCLE))
        # --- stop?
        if all(mo is Mode.ON_CIRCLE for mo in modes):
            if all_on_since is None:
                all_on_since = t
            if settle is not None and t - all_on_since >= settle:
                break
        else:
            all_on_since = None
        if t >= t_max - 1e-9:
            break
        # --- peer messages for the next step, then integrate eq. (1) exactly over dt
        peers = [PeerState(ids[i], xs[i], ys[i], ths[i], cmds[i].mode, cmds[i].anchor_x_m,
                           cmds[i].anchor_y_m, cmds[i].slot_rad) for i in range(n)]
        for i in range(n):
            c = cmds[i]
            v, w = c.v_mps, c.omega_radps
            if not (a.v_min_mps - eps <= v <= a.v_max_mps + eps) or abs(w) > a.omega_max_radps + eps:
                res.bound_violations += 1
            v = min(max(v, a.v_min_mps), a.v_max_mps)
            w = min(max(w, -a.omega_max_radps), a.omega_max_radps)
            th = ths[i]
            if abs(w) > 1e-9:
                th2 = th + w * dt
                xs[i] += v / w * (math.sin(th2) - math.sin(th))
                ys[i] -= v / w * (math.cos(th2) - math.cos(th))
                ths[i] = (th2 + math.pi) % (2 * math.pi) - math.pi
            else:
                xs[i] += v * dt * math.cos(th)
                ys[i] += v * dt * math.sin(th)
            vs[i] = v
        step += 1
    res.t_end_s = t
    res.steps = step + 1
    return res
