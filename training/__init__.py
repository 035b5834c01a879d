"""Offline side: the gymnasium landing environment, rewards, PPO training and evaluation.

Importing the package registers ``VSQPShipLanding-v0`` with gymnasium.
"""

import gymnasium as gym

ENV_ID = "VSQPShipLanding-v0"

if ENV_ID not in gym.registry:
    # The step limit is part of the env (the batched VecEnv needs it too), so no
    # TimeLimit wrapper is added here: max_episode_s in the config sets it.
    gym.register(id=ENV_ID, entry_point="training.env:VSQPShipLandingEnv")
