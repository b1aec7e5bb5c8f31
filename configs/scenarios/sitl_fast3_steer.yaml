# Three UAVs of sitl_fast3 (same circle, airframe, coordination) set up so that fast's rule 8 steers:
# UAVs 1 and 2 start on the circle (a fresh law rejoins there), 1.2 rad apart, and UAV 3 starts 1,500 m
# out facing the centre, where no speed on its radial line meets a free slot between them. It flies
# its cruise up to 1.4 rad off inbound to meet one (the kinematic simulator: UAV 3 on at 70.7 s
# without a loop; with rule 8 off, refused at its Decision Point and on at 109.0 s after a loop).
#   orbit demo configs/scenarios/sitl_fast3_steer.yaml --strategy fast [--autopilot arduplane]
name: sitl-fast3-steer
circle: {center_m: [0.0, 0.0], radius_m: 400.0}
airframe: {v_c_mps: 18.0, v_min_mps: 15.0, v_max_mps: 22.0, omega_max_radps: 0.15, r_uav_m: 2.0}
coordination: {clearance_c: 2.0, safety_distance_m: 10.0}
sim: {dt_s: 0.05, t_max_s: 600.0}
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
mission: {alt_m: 100.0}
uavs:
  - {id: 1, x_m: -306.4, y_m: -257.1, theta_deg: -50.0}
  - {id: 2, x_m: 128.6, y_m: -378.8, theta_deg: 18.8}
  - {id: 3, x_m: 1500.0, y_m: 0.0, theta_deg: 168.5}
