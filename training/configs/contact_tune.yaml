# The shipped default policy, stage 5: the deckhistcmd26-v1 policy (training/configs/
# deckhistcmd.yaml) fine-tuned from its policy file with touchdowns judged at contact.
# With 10 physics steps per guidance step the env finds the first 100 Hz step at the
# landing height, so the touchdown penalties see the impact the SITL sees (the step's
# end reads it about 0.07 m/s soft), and a command delay is a transport delay.
# A policy file has no critic: a new one learns alone for 1M steps with the actor frozen
# (run.critic_warmup_steps), then both train 4M steps. The file kept no log_std, so the
# exploration noise is set small (-2.5; at -1 the fine-tune fell into the hover trap).
# Longer runs drift into hovering: 5M steps after the warm-up timed out 79 of 500 paper
# validation landings (docs/training_log.md).
# Reproduce, from the policy shipped before this one (runs/deckhistcmd2/policy.npz; without
# that run: git show be098df:companion/policies/default.npz > runs/prev.npz, and resume from it):
#   vsqp-train --config training/configs/contact_tune.yaml --resume runs/deckhistcmd2/policy.npz --out runs/contact_tune
# Seeded: run twice, it gave the same weights.
# Since 2026-12-17 each episode draws its gusts and lost commands at its reset (one draw per
# episode instead of one per step, for speed): a rerun now flies other gusts and losses than
# the run that made the shipped file, so it gives the same recipe, not the same weights.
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
  physics_substeps: 10
ppo: {n_envs: 256, n_steps: 64, batch_size: 4096, n_epochs: 5, gamma: 0.99, learning_rate: 5.0e-05,
  log_std_init: -2.5}
run:
  total_timesteps: 4000000
  seed: 0
  eval_episodes: 200
  eval_scenarios: [paper, 'seastate:5']
  critic_warmup_steps: 1000000
