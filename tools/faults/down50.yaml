# The 50 ms cell, downlink only: vehicle state and beacon 50 ms late (jitter 10 ms).
down:
  latency_s: 0.05
  jitter_s: 0.01
