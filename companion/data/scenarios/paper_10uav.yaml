name: paper-10uav
circle: {center_m: [0.0, 0.0], radius_m: 1000.0}
airframe: {v_c_mps: 10.0, v_min_mps: 8.0, v_max_mps: 12.0, omega_max_radps: 0.1, r_uav_m: 1.5}
coordination: {clearance_c: 2.0}
sim: {dt_s: 0.05, t_max_s: 4000.0}
uavs:
  - {id: 1, x_m: 3000.0, y_m: 1600.0, theta_deg: -20.0}
  - {id: 2, x_m: 2200.0, y_m: -1500.0, theta_deg: 120.0}
  - {id: 3, x_m: 1800.0, y_m: -2100.0, theta_deg: 100.0}
