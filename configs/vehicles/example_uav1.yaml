# One vehicle's companion on a real aircraft: Raspberry Pi UART to the flight controller's TELEM2
# (SERIAL2_PROTOCOL 2, 921600 baud), peers over the mesh radio's broadcast, frames signed.
#   orbit companion --config configs/vehicles/example_uav1.yaml --log-dir /var/log/orbit
# (the operator engages by selecting GUIDED on the ground station; or add --engage)
vehicle: {id: 1, autopilot: "/dev/ttyAMA0,921600"}
mission: {circle_lat_deg: 47.397742, circle_lon_deg: 8.545594, radius_m: 2000.0, alt_m: 120.0}
airframe: {v_c_mps: 20.0, v_min_mps: 16.0, v_max_mps: 24.0, omega_max_radps: 0.1, r_uav_m: 3.0}
coordination: {clearance_c: 2.0, safety_distance_m: 30.0}
peers:
  uri: "udp-bcast:14600"
  swarm_ids: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
  timeout_s: 1.5
  rate_hz: 5.0
  signing_key_hex: "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff"   # REPLACE: shared swarm key
guidance: {rate_hz: 10, max_bank_deg: 35, wind_margin_mps: 8, reposition_period_s: 10}
