# Rule 11 of the fast strategy, the direct join (README "The `fast` strategy"): sitl_fast3's airframe,
# circle and UAVs 2 and 3, with UAV 1 610 m out, the centre 0.475 rad to its left. At one second UAV 1
# leaves its loiter on its course, flies straight and makes its final right turn where the turn's
# circle touches the objective circle (kinematic: on at 17.5 s, all on at 45.0 s; with
# coordination.fast_direct_join: false, by the radial corridor, on at 53.4 s). On JSBSim (orbit demo) the
# autopilot's own loiter before the companion engages turns the aircraft by a varying amount, and
# the direct way is there only for some of the courses it then has.
#   orbit simulate configs/scenarios/fast_direct3.yaml
#   orbit demo configs/scenarios/fast_direct3.yaml --no-plots [--autopilot arduplane]
name: fast-direct3
circle: {center_m: [0.0, 0.0], radius_m: 400.0}
airframe: {v_c_mps: 18.0, v_min_mps: 15.0, v_max_mps: 22.0, omega_max_radps: 0.15, r_uav_m: 2.0}
coordination: {clearance_c: 2.0, safety_distance_m: 10.0, strategy: fast}
sim: {dt_s: 0.05, t_max_s: 600.0}
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
mission: {alt_m: 100.0}
uavs:
  - {id: 1, x_m: 610.0, y_m: 0.0, theta_deg: 152.78}
  - {id: 2, x_m: -300.0, y_m: 950.0, theta_deg: 0.0}
  - {id: 3, x_m: -400.0, y_m: -900.0, theta_deg: 180.0}
