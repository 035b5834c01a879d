"""Environment throughput: the single gymnasium env against the batched VecEnv.

Measures env steps per second (one step of one episode = one env step) with uniform
random actions, pre-drawn so the policy costs nothing, for the single
``VSQPShipLandingEnv`` and for ``VSQPShipLandingVecEnv`` at N = 1, 64, 1024, all in
one run so the ratios are measured side by side. Each figure is the median of
``--repeats`` timed blocks. Set ``--threads 1`` (default) to measure one core.

    python tools/bench/env_speed.py [--seconds 2] [--repeats 5] [--scenario paper-train]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time


def _limit_threads(n: int) -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(n)


def bench_single(scenario: str, seconds: float, repeats: int) -> float:
    import numpy as np

    from training.env import VSQPShipLandingEnv

    env = VSQPShipLandingEnv(ship=scenario)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (4096, 3)).astype(np.float32)
    rates = []
    i = 0
    for _ in range(repeats):
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(256):
                _, _, term, trunc, _ = env.step(actions[i & 4095])
                i += 1
                if term or trunc:
                    env.reset()
            steps += 256
        rates.append(steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def bench_vec(n: int, scenario: str, seconds: float, repeats: int) -> float:
    import numpy as np

    from training.env import make_vec_env

    env = make_vec_env(n, ship=scenario)
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (64, n, 3)).astype(np.float32)
    rates = []
    i = 0
    for _ in range(repeats):
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(16):
                env.step(actions[i & 63])
                i += 1
            steps += 16 * n
        rates.append(steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="length of one timed block")
    parser.add_argument("--repeats", type=int, default=5, help="timed blocks per configuration")
    parser.add_argument("--scenario", default="paper-train", help="ship scenario (training default)")
    parser.add_argument("--threads", type=int, default=1, help="BLAS/OpenMP threads")
    parser.add_argument("--sizes", default="1,64,1024", help="VecEnv sizes")
    args = parser.parse_args(argv)
    _limit_threads(args.threads)

    single = bench_single(args.scenario, args.seconds, args.repeats)
    print(f"scenario {args.scenario}, random actions, median of {args.repeats} x {args.seconds:.1f} s blocks")
    print(f"{'env':<24}{'steps/s':>14}{'x single':>10}")
    print(f"{'single gymnasium env':<24}{single:>14,.0f}{1.0:>10.1f}")
    for n in (int(s) for s in args.sizes.split(",")):
        rate = bench_vec(n, args.scenario, args.seconds, args.repeats)
        print(f"{f'VecEnv N={n}':<24}{rate:>14,.0f}{rate / single:>10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
