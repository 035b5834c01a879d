# A bad radio: 5 % of packets duplicated, 5 % held back 50 ms (reordered), 5 % with flipped bits.
down:
  duplicate: 0.05
  reorder: 0.05
  corrupt: 0.05
up:
  duplicate: 0.05
  reorder: 0.05
  corrupt: 0.05
