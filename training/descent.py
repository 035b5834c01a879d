"""Set a policy file's descent law: who flies the vertical over a calm deck's first metres
and a predictable deck's touchdown.

    python -m training.descent --policy FILE [--law calm-fast-v1+wave-dock-v5] [--out FILE]

The laws (``companion.observation.DESCENT_LAWS``: ``companion.guidance.CalmDescent``,
``companion.docking.WaveDock`` and ``WaveDockV2``, or a chain) are flight laws, not trained: the
file's network, normalisation and trim are written unchanged,
and ``--law none`` takes it off again. ``vsqp-train`` exports files without one; the shipped
file got its own by this command (``make train`` runs it after the recipe;
docs/training_log.md).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from companion.observation import DESCENT_LAWS
from companion.policy import PolicyFileError, load_policy, save_policy

DEFAULT_LAW = "calm-fast-v1+wave-dock-v5"


def run(policy_path: str | Path, law: str = DEFAULT_LAW, out: str | Path | None = None) -> Path:
    """Write ``policy_path`` with the descent law ``law`` to ``out`` (default: over it). A
    bad file or law is a PolicyFileError naming the file; a failed write an OSError."""
    policy = replace(load_policy(policy_path), descent=law)
    return save_policy(out or policy_path, policy)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.descent", description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", required=True, type=Path, help="the policy file")
    ap.add_argument("--law", default=DEFAULT_LAW, choices=DESCENT_LAWS, help=f"the descent law (default {DEFAULT_LAW})")
    ap.add_argument("--out", type=Path, help="where to write the file (default: over --policy)")
    args = ap.parse_args(argv)
    try:
        written = run(args.policy, args.law, args.out)
    except (PolicyFileError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {written}: descent law {args.law}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
