"""The bundled paper scenario converges with no violation and shows what the paper describes."""
from collections import Counter

from companion.scenario import load_scenario
from sitl.kinematic import simulate
from companion.field.record import summarize


def test_the_paper_scenario_converges_with_the_loiters_the_paper_describes():
    sc = load_scenario()
    assert len(sc.uavs) == 10 and (sc.uavs[0].x_m, sc.uavs[0].y_m) == (3000.0, 1600.0)
    res = simulate(sc)
    s = summarize(res.rows, sc.params, bound_violations=res.bound_violations,
                  min_sep=(res.min_sep_m, res.min_sep_t_s, res.min_sep_pair), violation_steps=res.violation_steps)
    assert s["run"]["converged"] and s["run"]["ok"]
    assert res.min_sep_m >= sc.params.safety_distance_m and res.violation_steps == 0 and res.bound_violations == 0
    clearance_loops = Counter(tr.uav_id for tr in res.transitions
                              if tr.mode == "COLLISION_AVOIDANCE" and "clearance blocked" in tr.reason)
    # the upper-right UAV (3000, 1600) loiters once at its Decision Point
    assert clearance_loops[1] == 1
    # a lower-left UAV loiters about three times for the traffic on the circle
    lower_left = [u.id for u in sc.uavs if u.x_m < 0 and u.y_m < 0]
    assert max(clearance_loops[i] for i in lower_left) == 3
    # a group from the lower right occupies the circle first
    arrivals = sorted((tr.t_s, tr.uav_id) for tr in res.transitions if tr.mode == "ON_CIRCLE")
    lower_right = {u.id for u in sc.uavs if u.x_m > 0 and u.y_m < 0}
    assert {i for _, i in arrivals[:3]} <= lower_right
    # the summary's loop count agrees with the law's own count
    by_id = {u["id"]: u for u in s["uavs"]}
    assert by_id[1]["ca_loops"] == 1
