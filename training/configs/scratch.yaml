# From scratch in about ten minutes on the 2-core machine: the actor first imitates pid-rel
# (behaviour cloning, run.warm_start), the critic learns alone, then PPO in three stages:
#   1. a lenient reward (crash 5, touchdown penalties 5 |v_dz| + 5 |v_rel_z|) that makes
#      landing pay more than hovering (from a random actor, or with default.yaml's first
#      stage, PPO settles into hovering: docs/training_log.md);
#   2. default.yaml's first-stage reward (crash 20, 30 |v_dz| + 10 |v_rel_z|, time 0.02);
#   3. the same reward with link faults (delays, lost commands) and gusts.
# Not the shipped policy. Measured 2026-12-17 (docs/training_log.md): 9.55M steps in 608 s;
# as the SITL (seed 10000) paper 91.8 % against the shipped file's 87.4 %, sea state 5
# 88.0 % against 93.0 %, the 50 ms + 10 % link 82.4 % against 79.4 %, mean d_xy 0.04 m
# against 0.12. Run longer in stage 3 it drifts into hovering (timeouts 58 of 500 at 12.55M).
# Reproduce: vsqp-train --config training/configs/scratch.yaml --out runs/scratch
env:
  ship: [paper-train, 'seastate:2', 'seastate:3', 'seastate:4', 'seastate:5']
  observation: deckhistcmd26-v1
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
  warm_start: pid-rel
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
