# From scratch with the fitted crest in the observation (deckcrestt29-v1): the actor first
# imitates the crest-hover-v1 teacher (companion.guidance.CrestHoverV1: hover under the fitted
# next crest where the fit explains the deck, pid-rel elsewhere; run.warm_start), the
# critic learns alone, then PPO in three stages as training/configs/scratch.yaml's:
#   1. a lenient reward (crash 5, touchdown penalties 5 |v_dz| + 5 |v_rel_z|);
#   2. crash 20, 30 |v_dz| + 10 |v_rel_z|, time 0.02;
#   3. the same reward with link faults (delays, lost commands) and gusts.
# The time guided is in the observation and the step limit ends the task, so a hover to
# the limit is not bootstrapped past (training/env.py).
# Measured 2026-12-17 (docs/training_log.md): 9.55M steps in 843 s. The shipped policy is
# this run fine-tuned by crest_tune.yaml, then by crest_contact.yaml.
# Reproduce: vsqp-train --config training/configs/crest.yaml --out runs/crest
env:
  ship: [paper-train, 'seastate:2', 'seastate:3', 'seastate:4', 'seastate:5']
  observation: deckcrestt29-v1
  model_gain_spread: 0.1
  model_lag_max_s: 0.1
  reward: {combination: R4, k3: 0.0, k4: 0.0, landing_bonus: 20.0, crash_penalty: 5.0, timeout_penalty: 40.0, out_of_bounds_penalty: 40.0,
    time_penalty: 0.05, k_vdz_lin: 5.0, k_vrel_lin: 5.0, k_dxy_lin: 20.0}
ppo: {n_envs: 256, n_steps: 64, batch_size: 4096, n_epochs: 5, gamma: 0.99, log_std_init: -1.0}
run:
  total_timesteps: 2000000
  seed: 0
  eval_episodes: 200
  eval_scenarios: [paper, 'seastate:5']
  critic_warmup_steps: 500000
  warm_start: crest-hover-v1
  warm_start_steps: 250000
  warm_start_epochs: 20
  stages:
  - timesteps: 4000000
    reward: {crash_penalty: 20.0, time_penalty: 0.02, k_vdz_lin: 30.0, k_vrel_lin: 10.0}
  - timesteps: 3000000
    reward: {crash_penalty: 20.0, time_penalty: 0.02, k_vdz_lin: 30.0, k_vrel_lin: 10.0}
    env:
      obs_delay_s: [0.0, 0.1]
      action_delay_s: [0.0, 0.1]
      action_loss: [0.0, 0.15]
      gust_m_s2: [0.0, 0.6]
