# Stage 4 of the shipped default policy: the default curriculum (default.yaml, trained with
# the model's exact pad acceleration) continued with the pad as the beacon and the
# companion see it (env pad_observation: beacon, the default: cm/s velocities and the
# estimated acceleration, which on the paper's model carries the random walk's noise).
# Trained from scratch on beacon observations, the default curriculum hovers (0 % after
# 24M steps, docs/training_log.md); continued from the exact-observation policy it adapts.
# Reproduce: vsqp-train --config training/configs/default.yaml --out runs/default  (24M steps)
#            vsqp-train --config training/configs/default_beacon.yaml --resume runs/default/model.zip \
#                       --out runs/default_beacon_ft
env:
  ship: [paper-train, seastate:2, seastate:3, seastate:4, seastate:5]
  observation: deck12-v1
  pad_observation: beacon
  model_gain_spread: 0.1
  model_lag_max_s: 0.1
  reward: {combination: R4, k3: 0.0, k4: 0.0, landing_bonus: 20.0, crash_penalty: 40.0,
           timeout_penalty: 40.0, out_of_bounds_penalty: 40.0, time_penalty: 0.05,
           k_vdz_lin: 30.0, k_vrel_lin: 20.0, k_dxy_lin: 20.0,
           near_deck_k: 2.0, near_deck_height_m: 1.0, near_deck_rel_k: 1.0}
ppo: {n_envs: 256, n_steps: 64, batch_size: 4096, n_epochs: 5, gamma: 0.99}
run:
  total_timesteps: 8000000
  seed: 0
  eval_episodes: 200
  eval_scenarios: [paper, seastate:3, seastate:4, seastate:5]
