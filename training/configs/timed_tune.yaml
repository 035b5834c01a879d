# Tried, not shipped (2026-12-16, third session): the contact fine-tune (contact_tune.yaml)
# with the deckhistcmdt27-v1 observation (deckhistcmd26 plus the time guided, so the step
# limit is part of the task and ends it without a bootstrap), a paper-heavy ship mix (the
# paper's model three times in seven), and a touchdown that pays more for landing at all
# (landing_bonus 50, crash_penalty 20, k_vdz_lin 15, k_vrel_lin 40).
# Validation (seed 10000, judged at contact, runs/s8/val.py) after 3M steps (checkpoint
# model_4015616_steps), against the shipped policy: paper 88.0 % (86.6), sea state 5
# 90.8 % (92.0), USV 99.7 % (99.3), Spotter 98.0 % (98.0): no clear gain, so not shipped.
# Every fine-tune without the time input drifted into hovering, and so did one with it
# while the step limit still truncated; with both, the timeouts stayed at 16-26 of 500
# paper landings flown as the SITL over this run, but 4M steps more brought the drift
# back (36-85; docs/training_log.md).
#   vsqp-train --config training/configs/timed_tune.yaml --resume companion/policies/default.npz --out runs/timed_tune
env:
  ship: [paper-train, paper-train, paper-train, 'seastate:2', 'seastate:3', 'seastate:4', 'seastate:5']
  observation: deckhistcmdt27-v1
  model_gain_spread: 0.1
  model_lag_max_s: 0.1
  reward: {combination: R4, k3: 0.0, k4: 0.0, landing_bonus: 50.0, crash_penalty: 20.0, timeout_penalty: 40.0,
    out_of_bounds_penalty: 40.0, time_penalty: 0.1, k_vdz_lin: 15.0, k_vrel_lin: 40.0, k_dxy_lin: 20.0,
    near_deck_k: 2.0, near_deck_height_m: 1.0, near_deck_rel_k: 1.0}
  obs_delay_s: [0.0, 0.1]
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
