# The 50 ms cell, the vehicle's downlink only (the beacon on time).
down_vehicle:
  latency_s: 0.05
  jitter_s: 0.01
