# The shipped default policy: training/configs/crest_tune.yaml's policy fine-tuned with
# touchdowns judged at contact (10 physics steps per guidance step, as contact_tune.yaml:
# the env finds the first 100 Hz step at the landing height, so the touchdown penalties see
# the impact the SITL sees; a command delay is a transport delay). The crest runs before it
# trained on the step's end, which reads impacts about 0.07 m/s soft: over the SITL the
# crest_tune policy touched down above 0.5 m/s 5 times in 40 clean landings, the file
# shipped before it 0 times (docs/training_log.md).
# A new critic learns alone for 1M steps (62 rollouts of 16,384), then both train 999,424
# steps (61 rollouts): on the validation episodes the later checkpoints landed faster and
# crashed more (paper as the SITL 86.8-89.2 % at 3-4M steps against 92.4 %).
# The export is trimmed (run.trim_episodes, training/trim.py: the offset from the pad centre the
# network settles at, measured on the training ships, moved onto the centre). The shipped file was
# trained before the key and trimmed afterwards by `python -m training.trim --policy FILE`, which
# measures the same episodes.
# Reproduce: vsqp-train --config training/configs/crest.yaml --out runs/crest
#            vsqp-train --config training/configs/crest_tune.yaml --resume runs/crest/policy.npz --out runs/crest_tune
#            vsqp-train --config training/configs/crest_contact.yaml --resume runs/crest_tune/policy.npz --out runs/crest_contact
#   or in one command: vsqp-train --config training/configs/shipped.chain.yaml --out runs/shipped
#   (at the shipped file's commit 68c5eeb, the three commands give it byte for byte in 647 s alone, the trim
#   included; at later commits a sibling: docs/training_log.md)
env:
  ship: [paper-train, 'seastate:2', 'seastate:3', 'seastate:4', 'seastate:5']
  observation: deckcrestt29-v1
  model_gain_spread: 0.1
  model_lag_max_s: 0.1
  obs_delay_s: [0.0, 0.1]
  action_delay_s: [0.0, 0.1]
  action_loss: [0.0, 0.15]
  gust_m_s2: [0.0, 0.6]
  physics_substeps: 10
  reward: {combination: R4, k3: 0.0, k4: 0.0, landing_bonus: 20.0, crash_penalty: 20.0, timeout_penalty: 100.0, out_of_bounds_penalty: 40.0,
    time_penalty: 0.02, k_vdz_lin: 30.0, k_vrel_lin: 10.0, k_dxy_lin: 20.0}
ppo: {n_envs: 256, n_steps: 64, batch_size: 4096, n_epochs: 5, gamma: 0.995, log_std_init: -1.0}
run:
  total_timesteps: 999424
  seed: 0
  eval_episodes: 200
  eval_scenarios: [paper, 'seastate:5']
  critic_warmup_steps: 1000000
  trim_episodes: 200
