# The paper's 10-UAV scenario (Section 4): R_o = 1 km, 10 m/s, 0.1 rad/s (R_l = 100 m), r_uav = 1.5 m.
# The paper's Fig. 7 was lost; UAV 1 is the one the text gives, (3000, 1600) heading -20 deg. The other
# nine are placed (satisfying Assumption 1) so that what the paper describes shows: a group from the
# lower right (2, 4, 5) occupies the circle first, UAV 1 loiters once at its Decision Point, and the
# lower-left UAV 6 loiters three times at its Decision Point for the traffic on the circle.
name: paper-10uav
circle: {center_m: [0.0, 0.0], radius_m: 1000.0}
airframe: {v_c_mps: 10.0, v_min_mps: 8.0, v_max_mps: 12.0, omega_max_radps: 0.1, r_uav_m: 1.5}
# nominal_turn_fraction 1.0: loiters planned at omega_max, the paper's ideal kinematics (an airframe
# needs authority above it: `orbit demo` flies it at 0.8, the default).
coordination: {clearance_c: 2.0, nominal_turn_fraction: 1.0}
sim: {dt_s: 0.05, t_max_s: 4000.0}
uavs:
  - {id: 1, x_m: 3000.0, y_m: 1600.0, theta_deg: -20.0}
  - {id: 2, x_m: 1400.0, y_m: -440.0, theta_deg: -105.0}
  - {id: 3, x_m: 560.0, y_m: -2070.0, theta_deg: 74.0}
  - {id: 4, x_m: 420.0, y_m: -1410.0, theta_deg: -79.0}
  - {id: 5, x_m: 1040.0, y_m: -950.0, theta_deg: -128.0}
  - {id: 6, x_m: -1790.0, y_m: -2190.0, theta_deg: 73.0}
  - {id: 7, x_m: -1040.0, y_m: -1390.0, theta_deg: -100.0}
  - {id: 8, x_m: -1740.0, y_m: 480.0, theta_deg: -136.0}
  - {id: 9, x_m: -1620.0, y_m: 900.0, theta_deg: 46.0}
  - {id: 10, x_m: -1400.0, y_m: 1300.0, theta_deg: -122.0}
