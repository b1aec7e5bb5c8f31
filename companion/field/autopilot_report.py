"""What ``orbit analyze`` reads about the autopilot a companion flew, from its ``decisions.jsonl``:
which backend (the ``stats`` line's ``autopilot``), and for PX4, which has no ``autopilot.tlog``
(MAVSDK carries its link), the offboard figures instead of the tlog's setpoint lag: the
parameters read at connect (COM_OF_LOSS_T, COM_OBL_RC_ACT, FW_AIRSPD_TRIM), setpoints sent, send
errors, stall stops (MAVSDK's re-sending stopped for a stalled companion), OFFBOARD retries and
the end of the setpoint stream after the operator left OFFBOARD."""
from __future__ import annotations

#: COM_OBL_RC_ACT values after which PX4 flies a manual-class mode (without RC: straight on)
MANUAL_CLASS = {0: "Position mode", 1: "Altitude mode", 2: "Manual"}


def autopilot_report(decisions: list[dict]) -> dict:
    stats = [r for r in decisions if r.get("event") == "stats"]
    last = stats[-1] if stats else {}
    kind = last.get("autopilot")
    ready = [r for r in decisions if r.get("event") == "ready"]
    if kind is None and ready:
        kind = "px4" if "params" in ready[-1] and "COM_OF_LOSS_T" in (ready[-1].get("params") or {}) else "ardupilot"
    out: dict = {"autopilot": kind}
    if kind != "px4":
        return out
    p = (ready[-1].get("params") if ready else None) or {}
    ev = [r.get("event") for r in decisions]
    out.update({"firmware": (ready[-1].get("reason", "").split(":")[0] if ready else None),
                "com_of_loss_t_s": p.get("COM_OF_LOSS_T"), "com_obl_rc_act": p.get("COM_OBL_RC_ACT"),
                "fw_airspd_trim_mps": p.get("FW_AIRSPD_TRIM"), "setpoints_sent": last.get("setpoints_sent"),
                "send_errors": last.get("send_errors"), "stall_stops": last.get("stall_stops"),
                "offboard_retries": ev.count("engage_retry"), "stream_stopped": ev.count("stream_stopped")})
    return out


def autopilot_flags(uav_id: int, rep: dict) -> list[str]:
    flags = []
    if rep.get("autopilot") != "px4":
        return flags
    obl = rep.get("com_obl_rc_act")
    if obl is not None and int(obl) in MANUAL_CLASS:
        flags.append(f"UAV {uav_id}: PX4 COM_OBL_RC_ACT {int(obl)} ({MANUAL_CLASS[int(obl)]}): after offboard loss it "
                     "flies a manual-class mode (set 5, Hold)")
    if rep.get("stall_stops"):
        flags.append(f"UAV {uav_id}: {rep['stall_stops']} stall stop(s): the companion stalled in OFFBOARD")
    if rep.get("send_errors"):
        flags.append(f"UAV {uav_id}: {rep['send_errors']} setpoint(s) MAVSDK could not send")
    return flags


def autopilot_line(rep: dict) -> str:
    if rep.get("autopilot") != "px4":
        return ""
    return (f"; PX4 offboard: {rep.get('setpoints_sent')} setpoints, {rep.get('send_errors')} send errors, "
            f"{rep.get('stall_stops')} stall stops, COM_OBL_RC_ACT {rep.get('com_obl_rc_act')}")
