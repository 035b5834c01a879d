# Stage 2 of the shipped default policy: training/configs/crest.yaml's policy fine-tuned with a longer
# horizon (gamma 0.995: the 40 s limit's penalty, 300 steps away, is worth 22 % of itself,
# 5 % at 0.99) and a timeout penalty of 100 (from 40), link faults and gusts on throughout.
# A policy file has no critic: a new one learns alone for 1M steps (62 rollouts of 16,384),
# then both train 1,998,848 steps (122 rollouts), the checkpoint the validation episodes
# (seed 10000) chose of those at 1, 2 and 4M: 1M steps later sea state 5 had fallen from
# 94.5 % to 82.5 % on the Table 2 episodes (docs/training_log.md).
# Reproduce: vsqp-train --config training/configs/crest.yaml --out runs/crest
#            vsqp-train --config training/configs/crest_tune.yaml --resume runs/crest/policy.npz --out runs/crest_tune
env:
  ship: [paper-train, 'seastate:2', 'seastate:3', 'seastate:4', 'seastate:5']
  observation: deckcrestt29-v1
  model_gain_spread: 0.1
  model_lag_max_s: 0.1
  obs_delay_s: [0.0, 0.1]
  action_delay_s: [0.0, 0.1]
  action_loss: [0.0, 0.15]
  gust_m_s2: [0.0, 0.6]
  reward: {combination: R4, k3: 0.0, k4: 0.0, landing_bonus: 20.0, crash_penalty: 20.0, timeout_penalty: 100.0, out_of_bounds_penalty: 40.0,
    time_penalty: 0.02, k_vdz_lin: 30.0, k_vrel_lin: 10.0, k_dxy_lin: 20.0}
ppo: {n_envs: 256, n_steps: 64, batch_size: 4096, n_epochs: 5, gamma: 0.995, log_std_init: -1.0}
run:
  total_timesteps: 1998848
  seed: 0
  eval_episodes: 200
  eval_scenarios: [paper, 'seastate:5']
  critic_warmup_steps: 1000000
