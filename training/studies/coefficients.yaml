name: coefficients
configs:
- training/configs/r5_k1.yaml
- training/configs/r5_k10.yaml
- training/configs/r5_k25.yaml
- training/configs/r5_k50.yaml
- training/configs/r5_k75.yaml
- training/configs/r5_k100.yaml
seeds:
- 0
- 1
workers: 2
eval:
  scenario: paper
  episodes: 200
  seed: 1000000
