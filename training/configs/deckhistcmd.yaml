# The shipped default policy, stages 3 and 4: the link-trained policy (training/configs/link.yaml)
# widened to the deckhistcmd26-v1 observation and fine-tuned twice for 8M steps on the same
# link faults and wind, at a third of the usual learning rate. deckhistcmd26-v1 is deck12-v1
# plus the pad's down position 0.5, 1.0, ... 4.0 s ago minus now (the heave's phase) and the
# last two commands sent (what is still on its way over a slow link).
# Widening (training/train.py, widen) starts from the old networks with zero weights on the
# new inputs, so the policy first acts exactly as the link-trained one. The same observation
# trained from scratch fell into the hover trap (docs/training_log.md).
# Reproduce (each command resumes the one before; the runs use a fixed seed):
#   vsqp-train --config training/configs/default.yaml --out runs/default
#   vsqp-train --config training/configs/link.yaml --resume runs/default/model.zip --out runs/link
#   vsqp-train --config training/configs/deckhistcmd.yaml --resume runs/link/model.zip --out runs/deckhistcmd
#   vsqp-train --config training/configs/deckhistcmd.yaml --resume runs/deckhistcmd/model.zip --out runs/deckhistcmd2
env:
  ship: [paper-train, 'seastate:2', 'seastate:3', 'seastate:4', 'seastate:5']
  observation: deckhistcmd26-v1
  model_gain_spread: 0.1
  model_lag_max_s: 0.1
  reward: {combination: R4, k3: 0.0, k4: 0.0, landing_bonus: 20.0, crash_penalty: 40.0, timeout_penalty: 40.0,
    out_of_bounds_penalty: 40.0, time_penalty: 0.1, k_vdz_lin: 30.0, k_vrel_lin: 20.0, k_dxy_lin: 20.0,
    near_deck_k: 2.0, near_deck_height_m: 1.0, near_deck_rel_k: 1.0}
  obs_delay_s: [0.0, 0.1]
  action_delay_s: [0.0, 0.1]
  action_loss: [0.0, 0.15]
  gust_m_s2: [0.0, 0.6]
ppo: {n_envs: 256, n_steps: 64, batch_size: 4096, n_epochs: 5, gamma: 0.99, learning_rate: 0.0001}
run:
  total_timesteps: 8000000
  seed: 0
  eval_episodes: 200
  eval_scenarios: [paper, 'seastate:3', 'seastate:4', 'seastate:5']
