# The 50 ms cell, uplink only: the companion's commands 50 ms late (jitter 10 ms).
up:
  latency_s: 0.05
  jitter_s: 0.01
