"""Kinematic swarm simulator: N unicycles of the paper's eq. (1), each flying its own law instance.

Fixed step ``dt``; every UAV's command is saturated to the airframe's bounds, then integrated
exactly over the step (a circular arc for constant ``(v, omega)``). Each step every law sees the
peers' messages of the step before (their state at its start, their mode, anchor and slot), filtered
by its own detection range inside the law. Deterministic for a given scenario.

Speed (tools/bench_sim.py; tests/test_sim_identity.py proves it flies as the plain simulator of
tests/reference_kinematic.py, bit for bit): one pass per UAV and step; each law is given only the
peers that can be within its detection range (a superset, in UAV order: the law's own range test
still decides); the peer messages are two sets of PeerState overwritten in place; separation pairs
are measured only when they could set a new minimum or a violation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from operator import itemgetter
from typing import Callable, Sequence

from companion.law import CoordinationLaw
from companion.scenario import Scenario
from companion.law.types import Mode, OwnState, PeerState


#: steps a pair that can be in view stays listed before its distance is measured again
_NEAR_STEPS = 20


@dataclass
class Transition:
    t_s: float
    uav_id: int
    mode: str
    reason: str


@dataclass
class SimResult:
    scenario: Scenario
    #: trajectory rows (t, id, x, y, theta, v, omega, state) at every sample
    rows: list[tuple] = field(default_factory=list)
    transitions: list[Transition] = field(default_factory=list)
    #: minimum pairwise centre distance over every step, its time and pair
    min_sep_m: float = math.inf
    min_sep_t_s: float = float("nan")
    min_sep_pair: tuple[int, int] = (0, 0)
    #: separation against time at every sample (t, min distance)
    separation: list[tuple[float, float]] = field(default_factory=list)
    violation_steps: int = 0
    bound_violations: int = 0
    t_end_s: float = 0.0
    steps: int = 0


def simulate(scenario: Scenario, sample_s: float | None = None,
             progress: Callable[[float, int], None] | None = None,
             dt_s: float | None = None, t_max_s: float | None = None,
             record: bool = True, observe: Callable[[float, list], None] | None = None,
             fixed_speed_mps: float | None = None) -> SimResult:
    """Fly the scenario; ``progress(t_s, n_on_circle)`` is called about once per simulated 10 s, and
    ``observe(t_s, laws)`` every step once every law has decided (tools/loops.py reads their memory).

    ``fixed_speed_mps``: every UAV flies this speed whatever its law asks (a turn rate within the
    bounds is still flown), as PX4's fixed-wing OFFBOARD flies its trim airspeed (sitl/px4/README.md),
    and its peer message carries the speed flown. A command outside the bounds still counts.

    ``record=False`` keeps no trajectory rows and no separation series (a campaign needs only the
    transitions and the figures); what the laws decide is the same either way.
    """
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
    updates = [law.update for law in laws]
    res = SimResult(scenario)
    rows_append = res.rows.append
    trans_append = res.transitions.append
    s_safe = p.safety_distance_m
    eps = 1e-9
    v_lo, v_hi, w_hi = a.v_min_mps, a.v_max_mps, a.omega_max_radps
    v_lo_e, v_hi_e, w_hi_e = v_lo - eps, v_hi + eps, w_hi + eps
    fly_lo, fly_hi = (v_lo, v_hi) if fixed_speed_mps is None else (fixed_speed_mps, fixed_speed_mps)
    w_lo = -w_hi
    sample_every = max(1, int(round(sample / dt)))
    progress_every = max(1, int(round(10.0 / dt)))
    on_circle = Mode.ON_CIRCLE
    mode_names = [""] * (max(Mode) + 1)         # by value: Mode.name is a property, costly per row
    for mo in Mode:
        mode_names[mo] = mo.name
    pi, two_pi = math.pi, 2 * math.pi
    sin, cos, hypot, sqrt = math.sin, math.cos, math.hypot, math.sqrt
    rng = range(n)
    all_on_since = None
    # Separation: the exact minimum over every step, without measuring every pair every step.
    # Each UAV moves at most v_max dt per step (a chord of its arc), so a pair at distance d cannot
    # come below a threshold T for (d - T) / (2 v_max dt) steps; it is measured again only then.
    # T = max(smallest distance so far, safety distance): no step whose minimum could set a new
    # smallest distance or count as a violation goes unmeasured. Distances that matter are taken
    # as the reference takes them, so the figures are the same bit for bit.
    # The distance is the reference's: sqrt(dx^2 + dy^2) up to 40 UAVs, numpy's hypot beyond (numpy
    # imported only then: it costs 0.1 s of a 1 s run); pairs compare on what it compares.
    big = n > 40
    if big:
        import numpy as np
        np_hypot = np.hypot
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    due: dict[int, list[int]] = {0: list(range(len(pairs)))}
    next_check = [0] * len(pairs)
    closure = 2.0 * v_hi * dt * (1.0 + 1e-6) + 1e-6
    # Peers in view: a law looks only at the peers within its detection range (its own test
    # decides), so each law is given only those that can be in range; the others would be skipped.
    # A pair measured D apart (both at one step) is out of range -- a law's position against the
    # peer's message of the step before -- for floor((D - R) / (2 v_max dt)) steps; measured again
    # only then. A pair that can be in range stays listed ``_NEAR_STEPS`` steps between measurements.
    # The lists keep the order of the UAVs, so what a law sees is what it would keep of all of them.
    # (``fast``'s rule 3 reads peers out to ``fast_traffic_reach`` detection ranges)
    reach = p.detection_range_m * (p.coordination.fast_traffic_reach if p.coordination.strategy == "fast" else 1.0)
    det_far = reach * (1.0 + 1e-6) + 1e-3
    near = [True] * len(pairs)
    det_due: dict[int, list[int]] = {0: list(range(len(pairs)))}
    in_view: list[list[int]] = [[j for j in rng if j != i] for i in rng]   # as ``near``: all of them
    pick_views = [_picker(view) for view in in_view]
    step = 0
    t = 0.0
    # Peer messages: two sets of PeerState, one written while the laws read the other (the step
    # before's), each overwritten in place, not made anew every step. So a law must keep no
    # PeerState past its tick: tests/test_sim_identity.py flies the same against fresh messages.
    nan = math.nan
    msgs = [[PeerState(u, nan, nan, nan, Mode.INITIAL_LOITER, nan, nan, nan) for u in ids] for _ in range(2)]
    views_of: list = [None, None]      # per set: (the pick_views they follow, what each law is given)
    seen_by: list[Sequence[PeerState]] = [() for _ in rng]    # no messages yet at the first step
    # next step's state; the lists swap each step (this step's positions stay for the separation)
    xs2, ys2, ths2 = [0.0] * n, [0.0] * n, [0.0] * n
    owns = [OwnState(nan, nan, nan, nan) for _ in rng]
    while True:
        t = step * dt
        sampled = step % sample_every == 0
        keep_rows = sampled and record
        # --- each UAV: its law on the state of the step's start (the peers' of the step before, as
        # their last messages carry), the peer message it sends, then eq. (1) over the step
        n_on = 0
        out_of_bounds = 0
        sent = msgs[(step + 1) & 1]
        for i in rng:
            x, y, th = xs[i], ys[i], ths[i]
            own = owns[i]              # reused: a law reads its own state during the call only
            own.x_m, own.y_m, own.theta_rad, own.v_mps = x, y, th, vs[i]
            c = updates[i](own, seen_by[i], t)
            mo = c.mode
            if c.transitioned:
                trans_append(Transition(t, ids[i], mo.name, c.reason))
            if mo is on_circle:
                n_on += 1
            v, w = c.v_mps, c.omega_radps
            if keep_rows:
                rows_append((t, ids[i], x, y, th, v, w, mode_names[mo]))
            msg = sent[i]
            msg.x_m = x
            msg.y_m = y
            msg.theta_rad = th
            msg.mode = mo
            msg.anchor_x_m = c.anchor_x_m
            msg.anchor_y_m = c.anchor_y_m
            msg.slot_rad = c.slot_rad
            if not (fly_lo <= v <= fly_hi and w_lo <= w <= w_hi):    # (within: nothing to count or clamp)
                if not (v_lo_e <= v <= v_hi_e) or abs(w) > w_hi_e:
                    out_of_bounds += 1
                # min(max(v, lo), hi) written out (same values, NaN included), a call cheaper
                v = fly_lo if fly_lo > v else v
                v = fly_hi if fly_hi < v else v
                w = w_lo if w_lo > w else w
                w = w_hi if w_hi < w else w
            msg.v_mps = v
            if w > 1e-9 or w < -1e-9:       # abs(w) > 1e-9
                th2 = th + w * dt
                xs2[i] = x + v / w * (sin(th2) - sin(th))
                ys2[i] = y - v / w * (cos(th2) - cos(th))
                ths2[i] = (th2 + pi) % two_pi - pi
            else:
                xs2[i] = x + v * dt * cos(th)
                ys2[i] = y + v * dt * sin(th)
                ths2[i] = th
            vs[i] = v
        if observe is not None:
            observe(t, laws)
        # --- separation of this step's positions
        dmin = math.inf
        if n > 1:
            best = res.min_sep_m
            thr = best if best > s_safe else s_safe
            kmin, dk, dk2 = -1, math.inf, math.inf
            for k in due.pop(step, ()):
                if next_check[k] != step:
                    continue      # a stale entry: this pair was rescheduled
                i, j = pairs[k]
                dx, dy = xs[i] - xs[j], ys[i] - ys[j]
                if big:
                    d = hypot(dx, dy)
                    if d <= dk + 1e-6:    # a candidate: measure it as the reference does
                        dn = float(np_hypot(dx, dy))
                        if dn < dk or (dn == dk and k < kmin):
                            kmin, dk = k, dn
                else:
                    d2 = dx * dx + dy * dy
                    d = sqrt(d2)
                    if d2 < dk2 or (d2 == dk2 and k < kmin):
                        kmin, dk2, dk = k, d2, d
                if thr < math.inf:
                    nxt = step + 1 + (int((d - thr) / closure) if d > thr else 0)
                else:
                    nxt = step + 1
                next_check[k] = nxt
                lst = due.get(nxt)
                if lst is None:
                    due[nxt] = [k]
                else:
                    lst.append(k)
            # the pairs not measured are at least thr apart: neither a new smallest nor a violation
            if kmin >= 0 and dk < best:
                res.min_sep_m, res.min_sep_t_s = dk, t
                i, j = pairs[kmin]
                res.min_sep_pair = (ids[i], ids[j])
            if dk < s_safe:
                res.violation_steps += 1
            if keep_rows:         # the sample: the smallest distance of every pair, as the reference takes it
                sd, sd2 = math.inf, math.inf
                for i, j in pairs:
                    dx, dy = xs[i] - xs[j], ys[i] - ys[j]
                    if big:
                        if hypot(dx, dy) <= sd + 1e-6:
                            dn = float(np_hypot(dx, dy))
                            if dn < sd:
                                sd = dn
                    else:
                        d2 = dx * dx + dy * dy
                        if d2 < sd2:
                            sd2 = d2
                dmin = sd if big else sqrt(sd2)
        if keep_rows:
            res.separation.append((t, dmin))
        if progress is not None and step % progress_every == 0:
            progress(t, n_on)
        # --- stop? (the commands of a last step are not flown, so not counted against the bounds)
        if n_on == n:
            if all_on_since is None:
                all_on_since = t
            if settle is not None and t - all_on_since >= settle:
                break
        else:
            all_on_since = None
        if t >= t_max - 1e-9:
            break
        res.bound_violations += out_of_bounds
        # --- who is in view of whom next step (positions of this step, as ``sent`` carries them)
        changed = False
        for k in det_due.pop(step, ()):
            i, j = pairs[k]
            dx, dy = xs[i] - xs[j], ys[i] - ys[j]
            d = sqrt(dx * dx + dy * dy)
            q = int((d - det_far) / closure) if d > det_far else 0   # (NaN: in view)
            is_near = q < 1
            if is_near is not near[k]:
                near[k] = is_near
                changed = True
            nxt = step + (_NEAR_STEPS if is_near else q)
            lst = det_due.get(nxt)
            if lst is None:
                det_due[nxt] = [k]
            else:
                lst.append(k)
        if changed:
            for lst in in_view:
                lst.clear()
            for k, (i, j) in enumerate(pairs):   # i < j, in order: every list stays in UAV order
                if near[k]:
                    in_view[i].append(j)
                    in_view[j].append(i)
            pick_views = [_picker(view) for view in in_view]
        views = views_of[(step + 1) & 1]
        if views is None or views[0] is not pick_views:
            views = views_of[(step + 1) & 1] = (pick_views, [pick(sent) for pick in pick_views])
        seen_by = views[1]
        xs, xs2, ys, ys2, ths, ths2 = xs2, xs, ys2, ys, ths2, ths
        step += 1
    res.t_end_s = t
    res.steps = step + 1
    return res


def _picker(view: list[int]) -> Callable[[list], tuple]:
    """``items -> tuple(items[j] for j in view)``, at C speed where it can be."""
    if len(view) >= 2:
        return itemgetter(*view)
    if view:
        j = view[0]
        return lambda items: (items[j],)
    return lambda items: ()
