"""Go/no-go: is the mission flyable for these airframe bounds in this wind?

``orbit envelope CONFIG [--wind-mps W] [--roll-limit-deg B] [--autopilot arduplane|px4]``; CONFIG
is a scenario or a vehicle config. The roll limit is the autopilot's ROLL_LIMIT_DEG (ArduPlane,
default 45) or FW_R_LIM (PX4, default 50). On PX4, fixed-wing OFFBOARD flies FW_AIRSPD_TRIM: the
law's speed commands are not flown, so the speed-bounds limit below is what the law asks for, not
what the aircraft does (the output says so). Every figure is a closed form, so a test director can check it by hand:

- the law's loiters are ground circles of radius ``R_l`` flown at turn rate ``V_g / R_l`` (see
  the law): downwind ``V_g = v_c + W``, which must stay within ``omega_max`` — the wind the loiters
  are sized for is ``W_loiter = omega_max R_l - v_c`` (``coordination.design_wind_mps``);
- on the circle the virtual leader runs at ground speed ``v_c``, so the airspeed must swing by
  ``W`` about ``v_c`` inside ``[v_min, v_max]``: ``W_speed = min(v_max - v_c, v_c - v_min)``;
- the bank of a coordinated turn at ground speed ``V`` on a ground circle of radius ``R`` is at most
  about ``atan(V^2 / (g R))`` (downwind, crab neglected): ``R_l`` at ``v_c + W`` and ``R_o`` at
  ``v_c + W`` must stay under the roll limit: ``W_bank = sqrt(g R_l tan(limit)) - v_c``;
- the ground-speed margin upwind is ``v_min - W`` (must be positive, i.e. progress into wind even
  at the slowest airspeed).

The maximum wind is the smallest of ``W_loiter, W_speed, W_bank, v_min``; with ``coordination.strategy:
fast`` also ``coordination.design_wind_mps`` itself: its rules 9 and 10 let a UAV into the clearance
arc on ground speeds within ``[v_min - W, v_max + W]``, ``W`` that design wind (README, the ``fast``
strategy), so a wind above it voids their margin.
"""
from __future__ import annotations

import math
from pathlib import Path

from ..law.params import ConfigError, LawParams

G = 9.80665
#: autopilot -> (roll-limit parameter, its default in degrees)
ROLL_LIMIT = {"arduplane": ("ROLL_LIMIT_DEG", 45.0), "px4": ("FW_R_LIM", 50.0)}


def envelope(params: LawParams, wind_mps: float, roll_limit_deg: float = 45.0) -> dict:
    a = params.airframe
    r_l, r_o = params.r_l_m, params.circle.radius_m
    w = wind_mps
    lim = math.radians(roll_limit_deg)
    vg_down = a.v_c_mps + w
    bank_rl = math.degrees(math.atan(vg_down ** 2 / (G * r_l)))
    bank_ro = math.degrees(math.atan(vg_down ** 2 / (G * r_o)))
    w_loiter = a.omega_max_radps * r_l - a.v_c_mps
    w_speed = min(a.v_max_mps - a.v_c_mps, a.v_c_mps - a.v_min_mps)
    w_bank = math.sqrt(G * r_l * math.tan(lim)) - a.v_c_mps
    w_max = min(w_loiter, w_speed, w_bank, a.v_min_mps)
    w_fast = params.coordination.design_wind_mps if params.coordination.strategy == "fast" else math.inf
    w_max = min(w_max, w_fast)
    checks = [
        ("ground speed upwind at v_min (m/s)", a.v_min_mps - w, "> 0", a.v_min_mps - w > 0.0),
        ("loiter turn rate downwind (rad/s)", vg_down / r_l, f"<= omega_max {a.omega_max_radps:g}",
         vg_down / r_l <= a.omega_max_radps + 1e-12),
        ("airspeed swing on the circle (m/s)", w, f"<= {w_speed:g} (speed bounds about v_c)", w <= w_speed + 1e-12),
        ("bank in a loiter downwind (deg)", bank_rl, f"<= roll limit {roll_limit_deg:g}", bank_rl <= roll_limit_deg),
        ("bank on the circle downwind (deg)", bank_ro, f"<= roll limit {roll_limit_deg:g}", bank_ro <= roll_limit_deg),
    ]
    if math.isfinite(w_fast):
        checks.append(("wind, for fast's rules 9 and 10 (m/s)", w, f"<= coordination.design_wind_mps {w_fast:g}",
                       w <= w_fast + 1e-12))
    return {
        "wind_mps": w,
        "roll_limit_deg": roll_limit_deg,
        "r_l_m": r_l,
        "r_o_m": r_o,
        "ground_speed_margin_mps": a.v_min_mps - w,
        "bank_loiter_downwind_deg": bank_rl,
        "bank_circle_downwind_deg": bank_ro,
        "max_wind_loiter_mps": w_loiter,
        "max_wind_speed_mps": w_speed,
        "max_wind_bank_mps": w_bank,
        "max_wind_fast_mps": w_fast,
        "max_wind_mps": w_max,
        "checks": checks,
        "go": all(ok for *_, ok in checks),
    }


def _load_params(path: str) -> LawParams:
    from ..yamlfile import read_yaml

    data = read_yaml(path, "a scenario or vehicle config YAML file")
    if isinstance(data, dict) and "uavs" in data:
        from ..scenario import parse_scenario
        return parse_scenario(data, path).params
    from ..vehicle import parse_vehicle_config  # the companion's vehicle or swarm config (shared blocks)
    return parse_vehicle_config(data, None, path, id_flag=None).params


def add_arguments(p) -> None:
    p.add_argument("config", help="scenario or vehicle config YAML")
    from ..argcheck import real
    p.add_argument("--wind-mps", type=real(0, 60, example="5"), default=0.0, help="steady wind speed, m/s (default 0)")
    p.add_argument("--roll-limit-deg", type=real(0, 90, lo_open=True, hi_open=True, example="45"), default=None,
                   help="the autopilot's roll limit: ROLL_LIMIT_DEG on ArduPlane (default 45), FW_R_LIM on PX4 "
                        "(default 50)")
    p.add_argument("--autopilot", choices=tuple(ROLL_LIMIT), default="arduplane",
                   help="whose parameters the figures are named after (default arduplane)")


def run(args) -> int:
    from rich.console import Console
    from rich.table import Table

    if not math.isfinite(args.wind_mps) or args.wind_mps < 0:
        raise ConfigError("--wind-mps", f"must be >= 0, got {args.wind_mps:g}", "give the wind speed in m/s")
    ap = getattr(args, "autopilot", "arduplane")
    roll_name, roll_default = ROLL_LIMIT[ap]
    roll = roll_default if args.roll_limit_deg is None else args.roll_limit_deg
    if not 0 < roll < 90:
        raise ConfigError("--roll-limit-deg", f"must be in (0, 90), got {roll:g}", f"give {roll_name} in degrees")
    params = _load_params(args.config)
    e = envelope(params, args.wind_mps, roll)
    t = Table(title=f"envelope: wind {e['wind_mps']:g} m/s, roll limit ({roll_name}) {e['roll_limit_deg']:g} deg, "
                    f"R_l {e['r_l_m']:.0f} m, R_o {e['r_o_m']:.0f} m", title_justify="left")
    for col in ("check", "value", "needs", "result"):
        t.add_column(col)
    for name, value, need, ok in e["checks"]:
        t.add_row(name, f"{value:.3f}", need, "[green]ok[/]" if ok else "[red]NO[/]")
    c = Console(soft_wrap=True)   # long lines stay one line when piped
    c.print(t)
    c.print(f"maximum wind: {e['max_wind_mps']:.2f} m/s  (loiter sizing {e['max_wind_loiter_mps']:.2f}, "
            f"speed bounds {e['max_wind_speed_mps']:.2f}, {roll_name} {e['max_wind_bank_mps']:.2f}, "
            f"progress upwind {params.airframe.v_min_mps:.2f}"
            + (f", fast's design wind {e['max_wind_fast_mps']:.2f}" if math.isfinite(e["max_wind_fast_mps"]) else "") + ")")
    if ap == "px4":
        c.print("[yellow]PX4[/]: fixed-wing OFFBOARD flies FW_AIRSPD_TRIM; the law's speed commands are not flown, so "
                "the speed-bounds figure is the law's demand, not the aircraft's (set FW_AIRSPD_TRIM = v_c)")
    if e["go"]:
        c.print("[green]GO[/]: the mission is flyable in this wind")
        return 0
    fix = "" if min(e["max_wind_loiter_mps"], e["max_wind_fast_mps"]) >= args.wind_mps else \
        f"; to fly it, set coordination.design_wind_mps >= {args.wind_mps:g} (larger loiters" + \
        (", and fast's rules 9 and 10 reckon with it)" if math.isfinite(e["max_wind_fast_mps"]) else ")")
    c.print(f"[red]NO-GO[/]: wind above what these bounds allow{fix}")
    return 1
