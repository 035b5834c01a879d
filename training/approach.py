"""Set a policy file's approach law: who flies the first metres of the descent over a calm deck.

    python -m training.approach --policy FILE [--law calm-fast-v1] [--out FILE]

The law (``companion.observation.APPROACH_LAWS``, ``companion.guidance.CalmApproach``) is a
flight law, not trained: the file's network and normalisation are written unchanged, and
``--law none`` takes it off again. ``vsqp-train`` exports files without one; the shipped
file got its own by this command (docs/training_log.md).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from companion.observation import APPROACH_LAWS
from companion.policy import PolicyFileError, load_policy, save_policy


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.approach", description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", required=True, type=Path, help="the policy file")
    ap.add_argument(
        "--law", default="calm-fast-v1", choices=APPROACH_LAWS, help="the approach law (default calm-fast-v1)"
    )
    ap.add_argument("--out", type=Path, help="where to write the file (default: over --policy)")
    args = ap.parse_args(argv)
    try:
        policy = replace(load_policy(args.policy), approach=args.law)
    except PolicyFileError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = save_policy(args.out or args.policy, policy)
    print(f"wrote {out}: approach {args.law}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
