# R5 with k5 = k6 = 50.
# Paper section 6: the coefficient study (Fig. 6).
env:
  ship:
  - paper-train
  observation: paper9-v1
  reward:
    combination: R5
    k1: 1.0
    k2: 2.0
    k3: 1.0
    k4: 1.0
    k5: 50.0
    k6: 50.0
    h_t_m: 10.0
ppo:
  n_envs: 256
  n_steps: 64
  batch_size: 4096
  n_epochs: 5
  gamma: 0.99
run:
  total_timesteps: 3000000
  seed: 0
  eval_episodes: 200
  eval_scenarios:
  - paper
