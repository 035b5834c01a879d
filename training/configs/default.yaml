# The first default policy shipped (2026-12-13; the shipped one now comes from
# training/configs/shipped.chain.yaml): PPO with the deck12-v1 observation (the paper's 9 values plus
# deck heave velocity, deck heave acceleration and the vehicle's own vertical velocity),
# domain-randomised ship motion (the paper's model and spectral seas of WMO sea states
# 2-5) and vehicle-model perturbations (gain +-10 %, up to 0.1 s extra lag), and a
# three-stage curriculum on the reward (FINDINGS.md: the paper's R_final alone falls into
# a hover trap):
#   1. learn to land at all: R_p + R_v, a landing bonus, crash/timeout/out-of-bounds
#      penalties and linear touchdown penalties on |v_dz|, |v_rel_z| and d_xy;
#   2. land softly: a dense penalty on the vehicle's vertical speed that grows near the deck;
#   3. land at the right moment and quickly: a dense near-deck penalty on the speed
#      relative to the deck, a larger crash penalty and a time cost.
# Reproduce: vsqp-train --config training/configs/default.yaml --out runs/default
env:
  ship: [paper-train, seastate:2, seastate:3, seastate:4, seastate:5]
  observation: deck12-v1
  model_gain_spread: 0.1
  model_lag_max_s: 0.1
  reward: {combination: R4, k3: 0.0, k4: 0.0, landing_bonus: 20.0, crash_penalty: 20.0,
           timeout_penalty: 40.0, out_of_bounds_penalty: 40.0, time_penalty: 0.02,
           k_vdz_lin: 30.0, k_vrel_lin: 10.0, k_dxy_lin: 20.0}
ppo: {n_envs: 256, n_steps: 64, batch_size: 4096, n_epochs: 5, gamma: 0.99}
run:
  total_timesteps: 10000000
  seed: 0
  eval_episodes: 200
  eval_scenarios: [paper, seastate:3, seastate:4, seastate:5]
  stages:
    - timesteps: 8000000
      reward: {near_deck_k: 2.0, near_deck_height_m: 1.0}
    - timesteps: 6000000
      reward: {near_deck_k: 2.0, near_deck_height_m: 1.0, near_deck_rel_k: 1.0, crash_penalty: 40.0,
               time_penalty: 0.05, k_vrel_lin: 20.0}
