"""PPO training throughput: our batched VecEnv against SB3's DummyVecEnv of the single env.

Both run the same SB3 PPO (MlpPolicy 64x64, one torch thread) for ``--steps`` env steps,
in one invocation so the ratio is measured side by side; the DummyVecEnv holds ``--dummy-envs``
copies of ``VSQPShipLandingEnv`` (SB3's usual way to vectorise a gymnasium env).

    python tools/bench/train_speed.py [--steps 300000] [--n-envs 256] [--dummy-envs 8]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def ppo_rate(venv, steps: int, n_steps: int, batch_size: int) -> float:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    vec = VecNormalize(venv)
    model = PPO("MlpPolicy", vec, n_steps=n_steps, batch_size=batch_size, n_epochs=5, device="cpu", seed=0, verbose=0)
    model.learn(total_timesteps=n_steps * venv.num_envs)  # warm-up: one rollout and update
    t0 = time.perf_counter()
    start = model.num_timesteps
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return (model.num_timesteps - start) / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300_000)
    p.add_argument("--n-envs", type=int, default=256)
    p.add_argument("--dummy-envs", type=int, default=8)
    args = p.parse_args(argv)
    from stable_baselines3.common.vec_env import DummyVecEnv

    from training.env import VSQPShipLandingEnv, make_vec_env

    ours = ppo_rate(make_vec_env(args.n_envs, observation="deck12-v1"), args.steps, 64, 4096)
    dummy_steps = max(args.steps // 10, 2048 * args.dummy_envs // 8)
    dummy = DummyVecEnv([lambda: VSQPShipLandingEnv(observation="deck12-v1") for _ in range(args.dummy_envs)])
    base = ppo_rate(dummy, dummy_steps, 256, 512)
    print("SB3 PPO env steps/s (MlpPolicy 64x64, 1 torch thread)")
    print(f"{'batched VecEnv N=' + str(args.n_envs):<32}{ours:>12,.0f}")
    print(f"{'DummyVecEnv of ' + str(args.dummy_envs) + ' single envs':<32}{base:>12,.0f}")
    print(f"{'ratio':<32}{ours / base:>12.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
