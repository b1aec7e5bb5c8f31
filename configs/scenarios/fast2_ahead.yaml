# Two UAVs of sitl_fast3 (same circle and airframe; c = 3) set up so that fast's rule 10 lets one in
# ahead of a peer on the circle: UAV 1 starts on the circle (a fresh law rejoins there) at 190 deg, and
# UAV 2 starts 1,500 m out on the x axis facing the centre. When UAV 2 reaches its Decision Point,
# UAV 1 is in the rear of its clearance arc, too far back to reach it at v_max while UAV 2 flies in at
# v_min: the paper's law refuses it and loops, fast goes in ahead (the kinematic simulator: all on at
# 56.5 s, closest pass 272.8 m; with strategy paper, a loop and all on at 117.0 s). The same from 180 to
# 200 deg (tests/test_fast_rule10.py flies it). For the kinematic simulator: under `orbit demo` the
# aircraft engage about 4 s in, not at these poses (UAV 1 flies out first, UAV 2 turns), and rule 10
# is not needed there.
#   orbit simulate configs/scenarios/fast2_ahead.yaml
name: fast2-ahead
circle: {center_m: [0.0, 0.0], radius_m: 400.0}
airframe: {v_c_mps: 18.0, v_min_mps: 15.0, v_max_mps: 22.0, omega_max_radps: 0.15, r_uav_m: 2.0}
coordination: {clearance_c: 3.0, safety_distance_m: 10.0, strategy: fast}
sim: {dt_s: 0.05, t_max_s: 600.0}
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
mission: {alt_m: 100.0}
uavs:
  - {id: 1, x_m: -393.9, y_m: -69.5, theta_deg: -80.0}
  - {id: 2, x_m: 1500.0, y_m: 0.0, theta_deg: 180.0}
