"""companion.follow.FollowWatch: the turn flown against the turn commanded (pure)."""
import math

from companion.follow import ALERT_RAD, WINDOW_S, FollowWatch


def run(watch, omega_cmd, omega_flown, t_end, dt=0.1, t0=0.0, course0=0.0, lag_s=0.0):
    out, course, t = [], course0, t0
    while t < t_end:
        w_cmd = omega_cmd(t)
        v = watch.update(t, math.remainder(course, 2 * math.pi), w_cmd)
        if v:
            out.append((round(t, 1), v[0]))
        course += omega_flown(t - lag_s) * dt
        t += dt
    return out, t, course


def test_a_following_aircraft_with_a_roll_lag_never_alerts():
    # commanded steps between +-omega_max every 7 s, flown 1 s late
    step = lambda t: 0.15 if int(t // 7) % 2 else -0.15     # noqa: E731
    out, _, _ = run(FollowWatch(), step, step, 200.0, lag_s=1.0)
    assert out == []


def test_an_aircraft_turning_the_other_way_alerts_within_the_window_and_clears_when_it_follows_again():
    w = FollowWatch()
    # PX4 holding its own clockwise loiter while a left turn is commanded
    out, t, c = run(w, lambda t: 0.05, lambda t: -0.126, 60.0)
    assert out and out[0][1] == "not_following"
    assert out[0][0] <= 0.9 * WINDOW_S + 1.0 + ALERT_RAD / 0.176       # as soon as the window and the error allow
    assert w.alerted
    out2, _, _ = run(w, lambda t: 0.05, lambda t: 0.05, t + 60.0, t0=t, course0=c)
    assert out2 and out2[0][1] == "following" and not w.alerted


def test_an_under_turn_of_half_the_command_at_omega_max_alerts_but_a_small_one_does_not():
    out, _, _ = run(FollowWatch(), lambda t: 0.15, lambda t: 0.075, 60.0)
    assert [k for _, k in out] == ["not_following"]
    out, _, _ = run(FollowWatch(), lambda t: 0.15, lambda t: 0.135, 300.0)     # 10 % under: 0.45 rad in 30 s
    assert out == []


def test_course_wrapping_gaps_and_bad_samples():
    w = FollowWatch()
    # a steady loiter through many wraps of +-pi is followed
    out, t, c = run(w, lambda t: 0.3, lambda t: 0.3, 100.0)
    assert out == []
    # a gap restarts the window (no verdict from half a window), a non-finite or old sample is ignored
    assert w.update(t + 5.0, 0.0, 0.3) is None and len(w._s) == 1
    assert w.update(t + 5.1, math.nan, 0.3) is None and w.update(t + 4.0, 0.0, 0.3) is None
    assert len(w._s) == 1
