# Three PX4 SIH fixed-wings (~12 m/s, 13.7 m/s at most; PX4 offboard flies FW_AIRSPD_TRIM) onto a
# 250 m circle. Homes (the takeoff points) 500-900 m south of the centre, spread East-West so the
# parallel runway climb-outs (SIH's initial heading) and the holds after takeoff stay apart.
# omega_max 0.15 rad/s: loiters at 0.8 of it, R_l = 12 / 0.12 = 100 m (about 11 deg of bank).
# R_o is 2.5 R_l, not 2 R_l (200 m until 2026-12-24): at PX4's fixed speed a loop at the Decision Point
# then lasts half the circle's period, and a UAV refused there came back each loop as one of two UAVs
# half a circle apart was in its clearance arc (tests/test_px4_scenario.py).
name: px4-3uav
circle: {center_m: [0.0, 0.0], radius_m: 250.0}
airframe: {v_c_mps: 12.0, v_min_mps: 10.0, v_max_mps: 13.5, omega_max_radps: 0.15, r_uav_m: 3.0}
coordination: {clearance_c: 2.0}
sim: {dt_s: 0.05, t_max_s: 900.0, settle_s: 60.0}
mission: {alt_m: 50.0}
uavs:
  - {id: 1, x_m: -500.0, y_m: -500.0, theta_deg: 90.0}
  - {id: 2, x_m: 0.0, y_m: -900.0, theta_deg: 90.0}
  - {id: 3, x_m: 500.0, y_m: -500.0, theta_deg: 90.0}
