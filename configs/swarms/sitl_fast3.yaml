# Three JSBSim SITL aircraft (orbit sitl, --base-port 5760) on a small fast mission, all on one host.
#   orbit radio --port 14600 &
#   orbit sitl configs/scenarios/sitl_fast3.yaml --base-port 5760 &
#   orbit companion --config configs/swarms/sitl_fast3.yaml --id 1 --engage --log-dir out/uav1   (and 2, 3)
# Shared: mission, airframe, coordination, peers, guidance. Per vehicle: id (= sysid) and autopilot URI.
swarm: {name: sitl-fast3}
mission: {circle_lat_deg: 47.397742, circle_lon_deg: 8.545594, radius_m: 400.0, alt_m: 100.0}
airframe: {v_c_mps: 18.0, v_min_mps: 15.0, v_max_mps: 22.0, omega_max_radps: 0.15, r_uav_m: 2.0}
coordination: {clearance_c: 2.0, safety_distance_m: 10.0}
peers: {uri: "relay:127.0.0.1:14600", timeout_s: 1.5, rate_hz: 5.0}
guidance: {rate_hz: 10, max_bank_deg: 35, wind_margin_mps: 5}
vehicles:
  - {id: 1, autopilot: "udpout:127.0.0.1:5760"}
  - {id: 2, autopilot: "udpout:127.0.0.1:5770"}
  - {id: 3, autopilot: "udpout:127.0.0.1:5780"}
