# gamma_tune.yaml (g1: a discount of 0.995, the time guided observed) fine-tuned from the
# shipped file with the vehicle's measured acceleration up to 80 ms older than the rest of
# the observation (env.accel_age_s), as the companion reads it (docs/reliability.md, "What
# the companion sees"). g1 lost 2 points and 9-12 more crashes of 500 offline with its
# acceleration 25-50 ms old, where the shipped file lost none: the SITL's ranking of them.
# Not shipped: offline 89.6 % against the shipped 87.4 %, over the SITL alike (40 landings
# a cell: clean 34 against 32, 10 % + 50 ms 28 against 28; docs/training_log.md).
#   vsqp-train --config training/configs/gamma_accage.yaml --resume runs/contact_tune/policy.npz --out runs/gamma_accage
env:
  ship: [paper-train, paper-train, paper-train, 'seastate:2', 'seastate:3', 'seastate:4', 'seastate:5']
  observation: deckhistcmdt27-v1
  model_gain_spread: 0.1
  model_lag_max_s: 0.1
  reward: {combination: R4, k3: 0.0, k4: 0.0, landing_bonus: 50.0, crash_penalty: 20.0, timeout_penalty: 40.0,
    out_of_bounds_penalty: 40.0, time_penalty: 0.1, k_vdz_lin: 15.0, k_vrel_lin: 40.0, k_dxy_lin: 20.0,
    near_deck_k: 2.0, near_deck_height_m: 1.0, near_deck_rel_k: 1.0}
  obs_delay_s: [0.0, 0.1]
  accel_age_s: [0.0, 0.08]
  action_delay_s: [0.0, 0.1]
  action_loss: [0.0, 0.15]
  gust_m_s2: [0.0, 0.6]
  physics_substeps: 10
ppo: {n_envs: 256, n_steps: 64, batch_size: 4096, n_epochs: 5, gamma: 0.995, learning_rate: 5.0e-05,
  log_std_init: -2.5}
run:
  total_timesteps: 4000000
  seed: 0
  eval_episodes: 200
  eval_scenarios: [paper, 'seastate:5']
  critic_warmup_steps: 1000000
