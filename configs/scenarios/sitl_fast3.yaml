# Three UAVs on a small fast mission: the scenario of configs/swarms/sitl_fast3.yaml (same circle,
# airframe and coordination; the circle's centre is the swarm file's circle_lat/lon = the origin).
#   orbit sitl configs/scenarios/sitl_fast3.yaml --base-port 5760
name: sitl-fast3
circle: {center_m: [0.0, 0.0], radius_m: 400.0}
airframe: {v_c_mps: 18.0, v_min_mps: 15.0, v_max_mps: 22.0, omega_max_radps: 0.15, r_uav_m: 2.0}
coordination: {clearance_c: 2.0, safety_distance_m: 10.0}
sim: {dt_s: 0.05, t_max_s: 600.0}
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
mission: {alt_m: 100.0}
uavs:
  - {id: 1, x_m: 1000.0, y_m: 200.0, theta_deg: 90.0}
  - {id: 2, x_m: -300.0, y_m: 950.0, theta_deg: 0.0}
  - {id: 3, x_m: -400.0, y_m: -900.0, theta_deg: 180.0}
