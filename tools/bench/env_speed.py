"""Environment throughput: the single gymnasium env against the batched VecEnv.

Measures env steps per second (one step of one episode = one env step) with uniform
random actions, pre-drawn so the policy costs nothing, for the single
``VSQPShipLandingEnv`` and for ``VSQPShipLandingVecEnv`` at N = 1, 64, 1024, all in
one run so the ratios are measured side by side. Each figure is the median of
``--repeats`` timed blocks. Set ``--threads 1`` (default) to measure one core.

    python tools/bench/env_speed.py [--seconds 2] [--repeats 5] [--scenario paper-train]

``--config training/configs/contact_tune.yaml`` benches the env a training config
builds (its ``env`` block: ship mix, observation, link faults, gusts) instead of a bare
scenario; ``--policy FILE`` flies a policy file instead of random actions, so episodes
last as long as in training (random actions crash within seconds, and resets are dear).
The policy's numpy forward pass is then inside the timing, for every size alike.
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import sys
import time


def _limit_threads(n: int) -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(n)


def env_settings(scenario: str, config: str | None):
    """The env's settings (an ``EnvConfig``): a training config's ``env`` block, or the bare scenario."""
    if config is None:
        from training.env import env_config

        return env_config({"ship": scenario})
    from training.train import load_train_config

    return load_train_config(config).env


def bench_single(settings, policy: str | None, seconds: float, repeats: int) -> float:

    from training.env import VSQPShipLandingEnv

    env = VSQPShipLandingEnv(settings)
    obs, _ = env.reset(seed=0)
    act = _actor(policy, 1)
    rates = []
    for _ in range(repeats):
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(256):
                obs, _, term, trunc, _ = env.step(act(obs[None])[0])
                if term or trunc:
                    obs, _ = env.reset()
            steps += 256
        rates.append(steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def bench_vec(n: int, settings, policy: str | None, seconds: float, repeats: int) -> float:
    from training.env import VSQPShipLandingVecEnv

    env = VSQPShipLandingVecEnv(n, settings)
    env.seed(0)
    obs = env.reset()
    act = _actor(policy, n)
    rates = []
    for _ in range(repeats):
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(16):
                obs = env.step(act(obs))[0]
            steps += 16 * n
        rates.append(steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def _actor(policy: str | None, n: int):
    """Actions ``(n, 3)`` from observations: the policy file's, or pre-drawn uniform ones."""
    import numpy as np

    if policy is not None:
        from companion.policy import load_policy

        return load_policy(policy).act
    actions = np.random.default_rng(0).uniform(-1, 1, (64, n, 3)).astype(np.float32)
    count = itertools.count()
    return lambda obs: actions[next(count) & 63]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="length of one timed block")
    parser.add_argument("--repeats", type=int, default=5, help="timed blocks per configuration")
    parser.add_argument("--scenario", default="paper-train", help="ship scenario (training default)")
    parser.add_argument("--threads", type=int, default=1, help="BLAS/OpenMP threads")
    parser.add_argument("--sizes", default="1,64,1024", help="VecEnv sizes")
    parser.add_argument("--config", help="bench the env block of this training config instead of --scenario")
    parser.add_argument("--policy", help="fly this policy file instead of random actions")
    args = parser.parse_args(argv)
    _limit_threads(args.threads)

    settings = env_settings(args.scenario, args.config)
    single = bench_single(settings, args.policy, args.seconds, args.repeats)
    what = f"config {args.config}" if args.config else f"scenario {args.scenario}"
    acts = f"policy {args.policy}" if args.policy else "random actions"
    print(f"{what}, {acts}, median of {args.repeats} x {args.seconds:.1f} s blocks")
    print(f"{'env':<24}{'steps/s':>14}{'x single':>10}")
    print(f"{'single gymnasium env':<24}{single:>14,.0f}{1.0:>10.1f}")
    for n in (int(s) for s in args.sizes.split(",")):
        rate = bench_vec(n, settings, args.policy, args.seconds, args.repeats)
        print(f"{f'VecEnv N={n}':<24}{rate:>14,.0f}{rate / single:>10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
