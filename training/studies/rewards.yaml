name: rewards
configs:
- training/configs/r1.yaml
- training/configs/r2.yaml
- training/configs/r3.yaml
- training/configs/r4.yaml
- training/configs/r5.yaml
- training/configs/r_final.yaml
seeds:
- 0
- 1
workers: 2
eval:
  scenario: paper
  episodes: 200
  seed: 1000000
