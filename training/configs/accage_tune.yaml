# contact_tune.yaml (the shipped policy's recipe) fine-tuned from the shipped file with the
# vehicle's measured acceleration up to 80 ms older than the rest of the observation
# (env.accel_age_s). Against the SITL's truth the companion reads it 15-20 ms older than the
# position on a clean link and 45-75 ms older on a 50 ms link with jitter
# (docs/reliability.md, "What the companion sees"); offline, 50 ms more of it costs the
# shipped file 9 points on the 50 ms + 10 % link (docs/training_log.md).
# Not shipped: it drifted into hovering (75.4 % on the paper case, 113 timeouts of 500).
#   vsqp-train --config training/configs/accage_tune.yaml --resume companion/policies/default.npz --out runs/accage_tune
env:
  ship: [paper-train, 'seastate:2', 'seastate:3', 'seastate:4', 'seastate:5']
  observation: deckhistcmd26-v1
  model_gain_spread: 0.1
  model_lag_max_s: 0.1
  reward: {combination: R4, k3: 0.0, k4: 0.0, landing_bonus: 20.0, crash_penalty: 40.0, timeout_penalty: 40.0,
    out_of_bounds_penalty: 40.0, time_penalty: 0.1, k_vdz_lin: 30.0, k_vrel_lin: 20.0, k_dxy_lin: 20.0,
    near_deck_k: 2.0, near_deck_height_m: 1.0, near_deck_rel_k: 1.0}
  obs_delay_s: [0.0, 0.1]
  accel_age_s: [0.0, 0.08]
  action_delay_s: [0.0, 0.1]
  action_loss: [0.0, 0.15]
  gust_m_s2: [0.0, 0.6]
  physics_substeps: 10
ppo: {n_envs: 256, n_steps: 64, batch_size: 4096, n_epochs: 5, gamma: 0.99, learning_rate: 5.0e-05,
  log_std_init: -2.5}
run:
  total_timesteps: 4000000
  seed: 0
  eval_episodes: 200
  eval_scenarios: [paper, 'seastate:5']
  critic_warmup_steps: 1000000
