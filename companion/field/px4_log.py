"""What ``orbit analyze`` reads from a PX4 flight log (ULog, parsed by ``pyulog``), for what the
companion's own logs cannot show: how PX4's controllers flew the OFFBOARD setpoints.

In OFFBOARD (nav_state 14), from the ULog's ``tecs_status``, ``vehicle_local_position``,
``airspeed_validated``, ``vehicle_attitude`` and ``vehicle_attitude_setpoint``:

- the time in OFFBOARD;
- TECS: the fraction of samples at full throttle (``FW_THR_MAX``) and in underspeed, the median
  airspeed against the setpoint and ``FW_AIRSPD_TRIM`` (its value at the end of the log), and the
  height error below TECS's altitude setpoint (rms, max). A trim the airframe cannot fly level
  runs TECS at full throttle, and it then trades height for the missing speed: a sink;
- the lag from PX4's roll setpoint to the roll (the same cross-correlation as the tlog's).

A ULog is found as ``*.ulg`` in the companion's log directory or given as ``--ulog ID=PATH``.
"""
from __future__ import annotations

import math
from pathlib import Path

from ..law.params import ConfigError

OFFBOARD_NAV_STATE = 14
#: flags: full throttle / underspeed in more than this fraction of OFFBOARD, or this far below
THROTTLE_SATURATED_FLAG = 0.10
UNDERSPEED_FLAG = 0.01
HEIGHT_BELOW_FLAG_M = 10.0
TOPICS = ["vehicle_status", "tecs_status", "vehicle_local_position", "airspeed_validated", "vehicle_attitude",
          "vehicle_attitude_setpoint"]


def bank_lag(cmd_t, cmd_v, att_t, att_v, max_lag_s: float = 3.0, step_s: float = 0.05) -> dict | None:
    """Lag of the bank ``att`` behind the commanded bank ``cmd`` (rad, time in s), by
    cross-correlating their changes (the steps, not the mean bank), and the bank error rms."""
    import numpy as np

    t0, t1 = max(cmd_t[0], att_t[0]), min(cmd_t[-1], att_t[-1])
    if t1 - t0 < 10.0:
        return None
    grid = np.arange(t0, t1, step_s)
    ci, ai = np.interp(grid, cmd_t, cmd_v), np.interp(grid, att_t, att_v)
    dc, da = np.diff(ci), np.diff(ai)
    best, lag = -np.inf, 0.0
    for k in range(0, int(round(max_lag_s / step_s)) + 1):
        a = dc[: len(dc) - k] if k else dc
        if len(a) < 20:
            break
        s = float(np.dot(a, da[k:]))
        if s > best:
            best, lag = s, k * step_s
    err = ai - ci
    return {"lag_s": round(lag, 2), "bank_error_rms_deg": round(math.degrees(float(np.sqrt(np.mean(err ** 2)))), 2),
            "samples": int(len(grid))}


def read_ulog(path: Path) -> tuple[dict, dict]:
    """(topic -> field arrays of its first instance, parameters at the end of the log)."""
    try:
        from pyulog import ULog
        u = ULog(str(path), TOPICS)
    except Exception as exc:  # noqa: BLE001 - pyulog raises many kinds on a file that is not a ULog
        raise ConfigError("--ulog", f"{path}: not a readable PX4 ULog ({type(exc).__name__}: {exc})",
                          "give the .ulg file from the PX4 SD card's log/ folder") from None
    data = {d.name: d.data for d in u.data_list if d.multi_id == 0}
    if "vehicle_status" not in data or not len(data["vehicle_status"]["timestamp"]):
        raise ConfigError("--ulog", f"{path}: no vehicle_status in it: not a PX4 flight log",
                          "give the .ulg file from the PX4 SD card's log/ folder")
    params = dict(u.initial_parameters)
    for _t, name, value in u.changed_parameters:
        params[name] = value
    return data, params


def px4_log_report(path: Path) -> dict:
    import numpy as np

    data, params = read_ulog(path)
    out: dict = {"ulog": str(path), "offboard_s": 0.0, "fw_airspd_trim_mps": params.get("FW_AIRSPD_TRIM")}
    vs = data["vehicle_status"]
    st, nav = vs["timestamp"] / 1e6, vs["nav_state"]

    def offboard(t):
        i = np.clip(np.searchsorted(st, t, side="right") - 1, 0, len(st) - 1)
        return (nav[i] == OFFBOARD_NAV_STATE) & (t >= st[0])

    seg = np.diff(np.append(st, st[-1]))
    out["offboard_s"] = round(float(np.sum(seg[nav == OFFBOARD_NAV_STATE])), 1)
    ts = data.get("tecs_status")
    if ts is not None and len(ts["timestamp"]):
        tt = ts["timestamp"] / 1e6
        m = offboard(tt)
        if m.sum() >= 10:
            thr_max = float(params.get("FW_THR_MAX", 1.0))
            out["throttle_saturated_fraction"] = round(float(np.mean(ts["throttle_sp"][m] >= thr_max - 0.02)), 3)
            out["underspeed_fraction"] = round(float(np.mean(ts["underspeed_ratio"][m] > 0.05)), 3)
            out["airspeed_sp_median_mps"] = round(float(np.median(ts["equivalent_airspeed_sp"][m])), 2)
            lp = data.get("vehicle_local_position")
            if lp is not None and len(lp["timestamp"]):
                alt = lp["ref_alt"] - lp["z"]
                below = ts["altitude_sp"][m] - np.interp(tt[m], lp["timestamp"] / 1e6, alt)
                out["height_below_sp_rms_m"] = round(float(np.sqrt(np.mean(below ** 2))), 2)
                out["height_below_sp_max_m"] = round(float(np.max(below)), 2)
    asp = data.get("airspeed_validated")
    if asp is not None and len(asp["timestamp"]):
        m = offboard(asp["timestamp"] / 1e6)
        if m.sum() >= 10:
            out["airspeed_median_mps"] = round(float(np.median(asp["calibrated_airspeed_m_s"][m])), 2)
    att, sp = data.get("vehicle_attitude"), data.get("vehicle_attitude_setpoint")
    if att is not None and sp is not None and "roll_body" in sp and len(att["timestamp"]) and len(sp["timestamp"]):
        w, x, y, z = (att[f"q[{k}]"] for k in range(4))
        roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        at, spt = att["timestamp"] / 1e6, sp["timestamp"] / 1e6
        ma, ms = offboard(at), offboard(spt)
        if ma.sum() >= 50 and ms.sum() >= 50:
            out["roll_lag"] = bank_lag(spt[ms], sp["roll_body"][ms], at[ma], roll[ma])
    return out


def px4_log_flags(uav_id: int, rep: dict) -> list[str]:
    flags = []
    trim = rep.get("fw_airspd_trim_mps")
    sat = rep.get("throttle_saturated_fraction")
    if sat is not None and sat > THROTTLE_SATURATED_FLAG:
        flags.append(f"UAV {uav_id}: PX4 TECS at full throttle in {100 * sat:.0f}% of OFFBOARD (airspeed median "
                     f"{rep.get('airspeed_median_mps')} m/s for FW_AIRSPD_TRIM {trim}): the airframe cannot fly "
                     "its trim level, and TECS trades height for speed (set FW_AIRSPD_TRIM to what it flies: v_c)")
    us = rep.get("underspeed_fraction")
    if us is not None and us > UNDERSPEED_FLAG:
        flags.append(f"UAV {uav_id}: PX4 TECS in underspeed in {100 * us:.1f}% of OFFBOARD: height given up for "
                     "airspeed")
    below = rep.get("height_below_sp_max_m")
    if below is not None and below > HEIGHT_BELOW_FLAG_M:
        flags.append(f"UAV {uav_id}: PX4 {below:.0f} m below its altitude setpoint in OFFBOARD")
    return flags


def px4_log_line(rep: dict) -> str:
    lag = rep.get("roll_lag") or {}
    return (f"; PX4 log: OFFBOARD {rep.get('offboard_s')} s, full throttle "
            f"{rep.get('throttle_saturated_fraction')}, airspeed {rep.get('airspeed_median_mps')} m/s "
            f"(trim {rep.get('fw_airspd_trim_mps')}), height below setpoint rms {rep.get('height_below_sp_rms_m')} m, "
            f"roll lag {lag.get('lag_s', '-')} s")


def ulog_args(values: list[str] | None) -> dict[int, Path]:
    """``--ulog ID=PATH`` values -> {uav id: path}; ConfigError (exit 2) on a bad value or a missing file."""
    out: dict[int, Path] = {}
    for v in values or []:
        uid, sep, path = v.partition("=")
        if not sep or not uid.strip().isdigit() or not path:
            raise ConfigError("--ulog", f"{v!r} is not ID=PATH", "give e.g. --ulog 2=/media/sd/log/2026-12-14/10_00_00.ulg")
        p = Path(path).expanduser()
        if not p.is_file():
            raise ConfigError("--ulog", f"{path}: no such file", "give the .ulg file from the PX4 SD card's log/ folder")
        out[int(uid)] = p
    return out
