"""A policy file's approach law (``approach: calm-fast-v1``): over a calm deck the descent's
first metres are a braking curve, the network flies the rest; over any other deck the
network flies it all. The key, the law, the command that sets it, and its effect flown."""

from dataclasses import replace

import numpy as np
import pytest

from companion.guidance import CalmApproach, Kinematics, PpoGuidance
from companion.observation import ACCEL_LIMIT_NED_M_S2, get_layout
from companion.policy import SHIPPED_POLICY, Policy, PolicyFileError, load_policy, save_policy
from training import approach as approach_cli
from training.evaluate import run_episodes, scenario_config, summarise
from vsqp_common.crest_fit import SCHEDULES, CrestTracker

LAYOUT = "deckcrestt29-v3"


def _policy(**kw) -> Policy:
    size, rng = get_layout(LAYOUT).size, np.random.default_rng(3)
    w = (rng.normal(size=(8, size)) * 0.3, rng.normal(size=(3, 8)) * 0.3)
    return Policy(LAYOUT, "tanh", w, (np.zeros(8), np.zeros(3)), np.zeros(size), np.ones(size), 10.0, 1e-8, **kw)


def _kin(height_m, pad_up_m, rel_down_m_s=0.0, pad_accel_down=0.0) -> Kinematics:
    n = len(height_m)
    z = np.zeros((n, 3))
    pad = z.copy()
    pad[:, 2] = -np.asarray(pad_up_m, dtype=float)
    veh = pad.copy()
    veh[:, 2] -= np.asarray(height_m, dtype=float)
    vel = z.copy()
    vel[:, 2] = rel_down_m_s
    acc = z.copy()
    acc[:, 2] = pad_accel_down
    return Kinematics(veh, vel, z, pad, z.copy(), acc)


def test_the_tracker_spread_is_the_deviation_of_the_positions_since_the_reset():
    rng = np.random.default_rng(0)
    tracker = CrestTracker(2, 0.1, SCHEDULES["v3"])
    seen = [[], []]
    for step in range(260):  # past the 20 s memory
        if step == 50:
            tracker.reset(np.array([1]))
            seen[1] = []
        up = rng.normal(size=2) * np.array([0.05, 0.3])
        tracker.push(up)
        for i in range(2):
            seen[i].append(up[i])
        want = [np.std(s[-len(tracker.buf) :]) for s in seen]
        np.testing.assert_allclose(tracker.spread(), want, atol=1e-12)


def test_the_law_flies_a_calm_deck_down_to_the_handover_and_never_a_rough_one():
    law = CalmApproach(2)
    tracker = CrestTracker(2, 0.1, SCHEDULES["v3"])
    net = np.full((2, 3), 0.3)  # the network's command, whatever it is
    t = np.arange(200) * 0.1
    heave = np.stack([0.05 * np.sin(0.8 * t), 0.6 * np.sin(0.8 * t)], axis=1)  # calm, rough
    for step in range(19):  # under 2 s of deck: the network flies
        tracker.push(heave[step])
        out = law.command(_kin([9.0, 9.0], heave[step]), net, tracker)
        np.testing.assert_array_equal(out, net)
    flew = []
    for step in range(19, 60):
        tracker.push(heave[step])
        height = 9.0 - 0.2 * (step - 19)  # down through the handover height at 4 m
        out = law.command(_kin([height, height], heave[step], rel_down_m_s=1.0, pad_accel_down=0.2), net, tracker)
        np.testing.assert_array_equal(out[:, :2], net[:, :2])  # the network's horizontal
        np.testing.assert_array_equal(out[1], net[1])  # the rough deck: the network throughout
        flew.append(out[0, 2] != net[0, 2])
        if out[0, 2] != net[0, 2]:
            rate = min(np.sqrt(1.4**2 + 2 * 0.8 * (height - 4.0)), 2.5)
            want = np.clip(3.0 * (rate - 1.0) + 0.2, -ACCEL_LIMIT_NED_M_S2[2], ACCEL_LIMIT_NED_M_S2[2])
            assert out[0, 2] == pytest.approx(want)
    assert flew[0] and not flew[-1] and flew == sorted(flew, reverse=True)  # flies, then hands over for good
    assert law.handed_over.all()
    tracker.push(heave[60])
    climbed = law.command(_kin([8.0, 8.0], heave[60]), net, tracker)
    np.testing.assert_array_equal(climbed, net)  # back over 4 m: still handed over
    law.reset(np.array([0]))
    tracker.reset(np.array([0]))
    assert not law.handed_over[0] and law.handed_over[1]


def test_a_calm_deck_once_rough_is_handed_over():
    law = CalmApproach(1)
    tracker = CrestTracker(1, 0.1, SCHEDULES["v3"])
    net = np.zeros((1, 3))
    for step in range(40):
        up = np.array([0.0 if step < 30 else 1.5])  # a jump: the deck's deviation crosses 0.1 m
        tracker.push(up)
        out = law.command(_kin([9.0], up), net, tracker)
        assert (out[0, 2] != 0.0) == (19 <= step < 30), step  # 2 s of deck at the 20th sample


def test_the_approach_key_round_trips_and_bad_ones_are_refused(tmp_path):
    policy = _policy(approach="calm-fast-v1")
    back = load_policy(save_policy(tmp_path / "a.npz", policy))
    assert back.approach == "calm-fast-v1" and back.identity.endswith("approach calm-fast-v1")
    assert load_policy(save_policy(tmp_path / "n.npz", replace(policy, approach="none"))).approach == "none"
    with pytest.raises(PolicyFileError, match="x.npz: unknown approach law 'fast'"):
        replace(policy, approach="fast", path="x.npz")
    size = get_layout("deck12-v1").size
    with pytest.raises(PolicyFileError, match="approach law calm-fast-v1 needs a deck_crest layout"):
        Policy(
            "deck12-v1",
            "tanh",
            (np.zeros((3, size)),),
            (np.zeros(3),),
            np.zeros(size),
            np.ones(size),
            10.0,
            1e-8,
            approach="calm-fast-v1",
        )


def test_the_command_sets_the_law_and_takes_it_off(tmp_path, capsys):
    src = save_policy(tmp_path / "in.npz", _policy())
    out = tmp_path / "out.npz"
    assert approach_cli.main(["--policy", str(src), "--out", str(out)]) == 0
    assert load_policy(out).approach == "calm-fast-v1" and load_policy(src).approach == "none"
    a, b = load_policy(out), load_policy(src)
    np.testing.assert_array_equal(a.act(np.ones(a.obs_size)), b.act(np.ones(b.obs_size)))  # the network unchanged
    assert approach_cli.main(["--policy", str(out), "--law", "none"]) == 0
    assert load_policy(out).approach == "none"
    (tmp_path / "junk.npz").write_bytes(b"junk")
    assert approach_cli.main(["--policy", str(tmp_path / "junk.npz")]) == 2
    assert "junk.npz" in capsys.readouterr().err
    deck = tmp_path / "deck12.npz"
    size = get_layout("deck12-v1").size
    save_policy(
        deck,
        Policy("deck12-v1", "tanh", (np.zeros((3, size)),), (np.zeros(3),), np.zeros(size), np.ones(size), 10.0, 1e-8),
    )
    assert approach_cli.main(["--policy", str(deck)]) == 2
    assert "needs a deck_crest layout" in capsys.readouterr().err


@pytest.mark.slow
def test_the_shipped_network_lands_a_calm_deck_sooner_with_the_law_and_a_rough_one_as_well():
    """On a calm spectral sea (0.3 m significant height: the deck's deviation about 0.07 m)
    the law takes the descent to 4 m and the landings come sooner, as softly. On sea state
    5 it hands over at once, or within a few seconds where a young sea reads calm for its
    first ones: the landings as good as the network's own."""
    shipped = load_policy(SHIPPED_POLICY)
    with_law, without = replace(shipped, approach="calm-fast-v1"), replace(shipped, approach="none")
    for scenario, episodes in (("spectral:0.3,8", 40), ("seastate:5", 40)):
        cfg = scenario_config(scenario)
        a = summarise(run_episodes(lambda n: PpoGuidance(with_law, n), cfg, episodes, 0)[0])
        b = summarise(run_episodes(lambda n: PpoGuidance(without, n), cfg, episodes, 0)[0])
        assert a["success_rate"] >= b["success_rate"] - 0.03, (scenario, a, b)
        assert a["v_rel_z"]["mean"] <= b["v_rel_z"]["mean"] + 0.03, (scenario, a["v_rel_z"], b["v_rel_z"])
        if scenario.startswith("spectral"):
            assert a["success_rate"] >= 0.9 and a["ttc"]["mean"] < b["ttc"]["mean"] - 0.5, (a["ttc"], b["ttc"])
