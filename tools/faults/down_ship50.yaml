# The 50 ms cell, the beacon's downlink only (the vehicle on time).
down_ship:
  latency_s: 0.05
  jitter_s: 0.01
