"""On the circle nothing but the slot used to set the speed: a UAV held back behind its slot chased
it at v_max and overtook the one ahead. The guard caps the speed by the gap ahead (v_min at the
safety distance), a UAV far from its slot takes the free slot where it is, and a fresh law on an
aircraft already circulating rejoins there when the circle around it is clear (re-entry after an
interruption), otherwise it goes through the join protocol from where it is."""
import math

from hypothesis import HealthCheck, assume, given, settings, strategies as st

from companion.law import CoordinationLaw
from companion.law.types import Mode, OwnState, PeerState
from sitl.generate import random_starts
from tests.helpers import advance, loiters_gap_m, paper_params


def on_circle_pose(p, beta):
    r = p.circle.radius_m
    return r * math.cos(beta), r * math.sin(beta), beta + math.pi / 2


def as_peer(uid, x, y, th, c):
    return PeerState(uid, x, y, th, c.mode, c.anchor_x_m, c.anchor_y_m, c.slot_rad)


def test_that_a_fresh_law_on_the_circle_rejoins_there_when_clear_and_not_when_a_peer_is_near():
    p = paper_params()
    x, y, th = on_circle_pose(p, 0.3)
    c = CoordinationLaw(1, p).update(OwnState(x, y, th, 10.0), [], 0.0)
    assert c.mode is Mode.ON_CIRCLE and "rejoined" in c.reason
    assert math.isclose(c.slot_rad, 0.3, abs_tol=1e-9)
    # a peer on the circle 40 m ahead: not clear, back to the join protocol (flies out first)
    bx, by, bth = on_circle_pose(p, 0.3 + 40.0 / p.circle.radius_m)
    ahead = PeerState(2, bx, by, bth, Mode.ON_CIRCLE, bx, by, 0.34)
    c = CoordinationLaw(1, p).update(OwnState(x, y, th, 10.0), [ahead], 0.0)
    assert c.mode is Mode.INITIAL_LOITER and "too near" in c.reason
    # heading the wrong way round: not a rejoin
    c = CoordinationLaw(1, p).update(OwnState(x, y, th + math.pi, 10.0), [], 0.0)
    assert c.mode is not Mode.ON_CIRCLE


def test_that_a_uav_whose_slot_is_ahead_of_the_one_in_front_never_closes_below_the_safety_distance():
    p = paper_params(safety_distance_m=10.0)
    dt = 0.1
    lead = CoordinationLaw(1, p)
    follow = CoordinationLaw(2, p)
    ps = {1: list(on_circle_pose(p, 0.0)), 2: list(on_circle_pose(p, -30.0 / p.circle.radius_m))}
    cmds = {1: lead.update(OwnState(*ps[1], 10.0), [], 0.0), 2: follow.update(OwnState(*ps[2], 10.0), [], 0.0)}
    # the follower believes its slot is 200 m ahead of where it is (it was held back): the old law chased it
    follow.m.slot_alpha0, follow.m.slot_t0 = 170.0 / p.circle.radius_m, 0.0
    order_ok, dmin, t = True, math.inf, 0.0
    while t < 300.0:
        peers = [as_peer(i, *ps[i], cmds[i]) for i in (1, 2)]
        cmds = {1: lead.update(OwnState(*ps[1], cmds[1].v_mps), peers, t),
                2: follow.update(OwnState(*ps[2], cmds[2].v_mps), peers, t)}
        for i in (1, 2):
            ps[i] = list(advance(*ps[i], cmds[i].v_mps, cmds[i].omega_radps, dt))
        dmin = min(dmin, math.hypot(ps[1][0] - ps[2][0], ps[1][1] - ps[2][1]))
        gap = (math.atan2(ps[1][1], ps[1][0]) - math.atan2(ps[2][1], ps[2][0])) % (2 * math.pi)
        order_ok = order_ok and gap < math.pi
        t += dt
    assert order_ok, "the follower overtook"
    assert dmin >= p.safety_distance_m
    assert cmds[2].mode is Mode.ON_CIRCLE


def _fly_perturbed(p, seed, n, victim, t_perturb, push_m, dt=0.25, t_max=6000.0):
    starts = random_starts(n, p, seed)
    laws = {u.id: CoordinationLaw(u.id, p) for u in starts}
    st_ = {u.id: [u.x_m, u.y_m, u.theta_rad, p.airframe.v_c_mps] for u in starts}
    cmds = {}
    peers: list[PeerState] = []
    dmin, t, perturbed = math.inf, 0.0, False
    vid = starts[victim % n].id
    while t < t_max:
        if not perturbed and t >= t_perturb:
            perturbed = True
            x, y = st_[vid][0], st_[vid][1]
            r = math.hypot(x, y)
            st_[vid][0], st_[vid][1] = x * (r + push_m) / r, y * (r + push_m) / r
            laws[vid] = CoordinationLaw(vid, p)          # restart: a fresh law, where it really is
        cmds = {i: laws[i].update(OwnState(*st_[i]), peers, t) for i in laws}
        if all(c.mode is Mode.ON_CIRCLE for c in cmds.values()) and perturbed:
            break
        peers = [as_peer(i, *st_[i][:3], cmds[i]) for i in laws]
        for i, c in cmds.items():
            x, y, th = advance(*st_[i][:3], c.v_mps, c.omega_radps, dt)
            st_[i] = [x, y, th, c.v_mps]
        ids = list(st_)
        for a in range(len(ids)):
            for b in range(a + 1, len(ids)):
                dmin = min(dmin, math.hypot(st_[ids[a]][0] - st_[ids[b]][0], st_[ids[a]][1] - st_[ids[b]][1]))
        t += dt
    return cmds, dmin, t


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), n=st.integers(2, 6), victim=st.integers(0, 5),
       t_perturb=st.floats(50.0, 600.0), push_m=st.floats(-30.0, 30.0))
def test_random_swarms_with_one_uav_restarted_and_pushed_off_stay_apart_and_converge(seed, n, victim, t_perturb,
                                                                                     push_m):
    p = paper_params(safety_distance_m=10.0)
    assume(loiters_gap_m(random_starts(n, p, seed), p) >= p.safety_distance_m)     # see tests/helpers.py
    cmds, dmin, t = _fly_perturbed(p, seed, n, victim, t_perturb, push_m)
    assert all(c.mode is Mode.ON_CIRCLE for c in cmds.values()), f"not all on the circle by {t:.0f} s"
    assert dmin >= p.safety_distance_m, dmin
