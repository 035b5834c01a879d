# Tried, not shipped (2026-12-16, fourth session): the time-guided fine-tune
# (timed_tune.yaml) with a longer horizon, gamma 0.995 (0.99 before). At 0.99 the 40 s step
# limit lies 400 steps ahead, discounted to nothing, and every fine-tune drifted into
# hovering until it; at 0.995 the timeouts fell over the run instead of rising (26 to 17 of
# 500 paper landings flown as the SITL over its checkpoints), and 4M steps more kept them
# at 15-18.
# Validation (seed 10000, judged at contact, the same episodes), against the shipped policy
# (contact_tune.yaml): paper 88.2 % (86.6), sea state 5 93.8 % (92.0; a two-sided sign test
# on the episodes only one of them lands: 11 against 2, p = 0.022), USV 99.7 % (99.3),
# Spotter 97.0 % (98.0). Over the SITL and the companion it lands worse: the fault matrix's
# clean cell, 60 landings on the same seeds, 48 with 8 unsafe against the shipped file's 55
# with 0 (7 seeds only the shipped file lands, none only g1: p = 0.02). Not shipped.
# docs/training_log.md.
#   vsqp-train --config training/configs/gamma_tune.yaml --resume runs/contact_tune/policy.npz --out runs/gamma_tune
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
ppo: {n_envs: 256, n_steps: 64, batch_size: 4096, n_epochs: 5, gamma: 0.995, learning_rate: 5.0e-05,
  log_std_init: -2.5}
run:
  total_timesteps: 4000000
  seed: 0
  eval_episodes: 200
  eval_scenarios: [paper, 'seastate:5']
  critic_warmup_steps: 1000000
