# Bursty loss on every channel: bursts of 0.5 s on average, one every 4.5 s (10 % of the time).
down:
  burst_s: 0.5
  burst_every_s: 4.5
up:
  burst_s: 0.5
  burst_every_s: 4.5
