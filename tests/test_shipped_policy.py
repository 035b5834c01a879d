"""Regression guard on the shipped default policy (issue: success >= 95 %, mean v_dz <= 0.15 m/s
on 50 episodes of the paper's test case)."""

import pytest

from companion.policy import SHIPPED_POLICY, load_policy
from training.evaluate import run_episodes, scenario_config, summarise


def test_shipped_policy_loads_without_torch_and_is_small():
    import subprocess
    import sys

    code = (
        "import sys; import companion.policy as p; pol = p.load_policy(); "
        "assert 'torch' not in sys.modules, 'torch imported'; print(pol.layout)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60)
    assert out.stdout.strip() in ("paper9-v1", "deck12-v1")
    assert SHIPPED_POLICY.stat().st_size < 2_000_000


@pytest.mark.slow
def test_shipped_policy_still_lands_the_paper_case():
    load_policy(SHIPPED_POLICY)
    infos, _ = run_episodes("ppo", scenario_config("paper"), 50, seed=2026)
    s = summarise(infos)
    assert s["success_rate"] >= 0.95, s
    assert s["v_dz"]["mean"] <= 0.15, s
