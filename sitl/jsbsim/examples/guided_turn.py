"""Fly one JSBSim SITL aircraft through a GUIDED turn and back to level, as a user would with pymavlink.

Start the SITL first (another terminal):   orbit sitl --speedup 1      (or python -m sitl.jsbsim.cli)
then:                                      python sitl/jsbsim/examples/guided_turn.py [udpout:127.0.0.1:5760]
"""
import math
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

url = sys.argv[1] if len(sys.argv) > 1 else "udpout:127.0.0.1:5760"
conn = mavutil.mavlink_connection(url, source_system=1, source_component=191)  # a companion computer
conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
hb = conn.wait_heartbeat(timeout=10)
if hb is None:
    sys.exit("no heartbeat: is the SITL running?")
sysid = hb.get_srcSystem()
print(f"heartbeat from sysid {sysid}, mode {mavutil.mode_string_v10(hb)}")


def ack(command):
    m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3, condition=f"COMMAND_ACK.command=={command}")
    return None if m is None else m.result


def state():
    """Drain what has arrived; return the latest position and attitude of our aircraft."""
    while conn.recv_match(blocking=False) is not None:
        pass
    return conn.messages.get("GLOBAL_POSITION_INT"), conn.messages.get("ATTITUDE")


conn.mav.command_long_send(sysid, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0,
                           mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15, 0, 0, 0, 0, 0)
print("GUIDED:", ack(mavutil.mavlink.MAV_CMD_DO_SET_MODE))
conn.mav.command_int_send(sysid, 1, 0, mavutil.mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 0, 20, 0, 0, 0, 0, 0)
print("speed 20 m/s:", ack(mavutil.mavlink.MAV_CMD_GUIDED_CHANGE_SPEED))


def fly(roll_deg, seconds):
    q = [math.cos(math.radians(roll_deg) / 2), math.sin(math.radians(roll_deg) / 2), 0.0, 0.0]
    end = time.monotonic() + seconds
    last = 0.0
    while time.monotonic() < end:
        conn.mav.set_attitude_target_send(0, sysid, 1, 198, q, 0, 0, 0, 0)
        if time.monotonic() - last > 1.0:
            last = time.monotonic()
            pos, att = state()
            if pos and att:
                print(f"  roll {math.degrees(att.roll):6.1f} deg  hdg {pos.hdg / 100:6.1f}  "
                      f"v {math.hypot(pos.vx, pos.vy) / 100:5.1f} m/s  alt {pos.relative_alt / 1000:6.1f} m")
        time.sleep(0.05)


print("turn right at 30 deg bank:")
fly(30, float(os.environ.get("TURN_S", "10")))
print("back to wings level:")
fly(0, float(os.environ.get("LEVEL_S", "6")))
pos, att = state()
print(f"done: roll {math.degrees(att.roll):.1f} deg, heading {pos.hdg / 100:.1f} deg")
