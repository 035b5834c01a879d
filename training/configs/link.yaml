# The shipped default policy, stage 2 of 2: the default policy (training/configs/default.yaml,
# trained from scratch) fine-tuned for 6M steps on link faults and wind, with the last
# curriculum stage's reward and a larger time cost. Per episode the env draws:
#   - the age of the observation, U(0, 0.1) s, and the command's transport delay, U(0, 0.1) s
#     (a 50 ms link each way is 0.05 + 0.05);
#   - the probability a command is lost, U(0, 0.15) (the autopilot flies the previous one);
#   - wind gusts, U(0, 0.6) m/s^2 (the SITL's --wind model).
# Adding these from scratch (in stage 2 or 3 of default.yaml) drove PPO into the hover
# trap (docs/training_log.md); starting from a policy that already lands did not.
# Reproduce:
#   vsqp-train --config training/configs/default.yaml --out runs/default
#   vsqp-train --config training/configs/link.yaml --resume runs/default/model.zip --out runs/link
env:
  ship: [paper-train, 'seastate:2', 'seastate:3', 'seastate:4', 'seastate:5']
  observation: deck12-v1
  model_gain_spread: 0.1
  model_lag_max_s: 0.1
  reward: {combination: R4, k3: 0.0, k4: 0.0, landing_bonus: 20.0, crash_penalty: 40.0, timeout_penalty: 40.0,
    out_of_bounds_penalty: 40.0, time_penalty: 0.1, k_vdz_lin: 30.0, k_vrel_lin: 20.0, k_dxy_lin: 20.0,
    near_deck_k: 2.0, near_deck_height_m: 1.0, near_deck_rel_k: 1.0}
  obs_delay_s: [0.0, 0.1]
  action_delay_s: [0.0, 0.1]
  action_loss: [0.0, 0.15]
  gust_m_s2: [0.0, 0.6]
ppo: {n_envs: 256, n_steps: 64, batch_size: 4096, n_epochs: 5, gamma: 0.99}
run:
  total_timesteps: 6000000
  seed: 0
  eval_episodes: 200
  eval_scenarios: [paper, 'seastate:3', 'seastate:4', 'seastate:5']
