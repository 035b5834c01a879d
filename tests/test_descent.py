"""A policy file's descent law (``descent: calm-fast-v1``): over a calm deck the landing's
first metres are a braking curve, the network flies the rest; over any other deck the
network flies it all. The key, the law, the command that sets it, and its effect flown."""

from dataclasses import replace

import numpy as np
import pytest

from companion.guidance import CalmDescent, Kinematics, PpoGuidance, make_descent
from companion.observation import ACCEL_LIMIT_NED_M_S2, HEAVE_LAGS_S, get_layout
from companion.policy import SHIPPED_POLICY, Policy, PolicyFileError, load_policy, save_policy
from training import descent as descent_cli
from training.evaluate import run_episodes, scenario_config, summarise
from vsqp_common.crest_fit import SCHEDULES, CrestTracker

LAYOUT = "deckcrestt29-v3"
DT_S = 0.1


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
    return Kinematics(veh, vel, z, pad, z.copy(), acc, np.zeros((n, len(HEAVE_LAGS_S))))


def _tracker(n: int = 1) -> CrestTracker:
    return CrestTracker(n, DT_S, SCHEDULES["v3"])


def test_the_tracker_spread_is_the_deviation_of_the_positions_since_the_reset():
    rng = np.random.default_rng(0)
    tracker = _tracker(2)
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
    law = CalmDescent(2)
    tracker = _tracker(2)
    net = np.full((2, 3), 0.3)  # the network's command, whatever it is
    t = np.arange(200) * DT_S
    heave = np.stack([0.05 * np.sin(0.8 * t), 0.6 * np.sin(0.8 * t)], axis=1)  # calm, rough
    for step in range(19):  # fewer than 20 samples of deck: the network flies
        tracker.push(heave[step])
        np.testing.assert_array_equal(law.command(_kin([9.0, 9.0], heave[step]), net, tracker), net)
    flew = []
    for step in range(19, 60):
        tracker.push(heave[step])
        height = 9.0 - 0.2 * (step - 19)  # down through the handover height at 4 m
        out = law.command(_kin([height, height], heave[step], rel_down_m_s=1.0, pad_accel_down=0.2), net, tracker)
        np.testing.assert_array_equal(out[:, :2], net[:, :2])  # the network's horizontal
        np.testing.assert_array_equal(out[1], net[1])  # the rough deck: the network throughout
        flew.append(out[0, 2] != net[0, 2])
        if out[0, 2] != net[0, 2]:
            rate = np.sqrt(1.4**2 + 2 * 0.8 * (height - 4.0))
            feed = -0.8 * 1.0 / rate if rate < 2.5 else 0.0  # the curve's own deceleration
            want = np.clip(3.0 * (min(rate, 2.5) - 1.0) + feed + 0.2, -ACCEL_LIMIT_NED_M_S2[2], ACCEL_LIMIT_NED_M_S2[2])
            assert out[0, 2] == pytest.approx(want)
    assert flew[0] and not flew[-1] and flew == sorted(flew, reverse=True)  # flies, then hands over for good
    assert law.handed_over.all() and law.flown_steps.tolist() == [sum(flew), 0] and not law.flew.any()
    tracker.push(heave[60])
    climbed = law.command(_kin([8.0, 8.0], heave[60]), net, tracker)
    np.testing.assert_array_equal(climbed, net)  # back over 4 m: still handed over
    law.reset(np.array([0]))
    assert not law.handed_over[0] and law.handed_over[1] and law.flown_steps[0] == 0


def test_a_calm_deck_once_rough_is_handed_over_and_so_is_a_hold():
    law = CalmDescent(1)
    tracker = _tracker()
    net = np.zeros((1, 3))
    for step in range(40):
        up = np.array([0.0 if step < 30 else 1.5])  # a jump: the deck's deviation crosses 0.1 m
        tracker.push(up)
        out = law.command(_kin([9.0], up), net, tracker)
        assert (out[0, 2] != 0.0) == (19 <= step < 30), step  # from the 20th sample
    law.reset(np.array([0]))
    tracker.reset(np.array([0]))
    for _ in range(25):
        tracker.push(np.zeros(1))
        law.command(_kin([9.0], [0.0]), net, tracker)
    assert law.flew[0]
    law.hand_over(np.array([0]))  # the companion held on stale data
    tracker.push(np.zeros(1))
    np.testing.assert_array_equal(law.command(_kin([9.0], [0.0]), net, tracker), net)


def test_the_braking_curve_hands_over_at_the_rate_it_names():
    """Closed loop, a point mass that answers the command with a 0.1 s lag (the vehicle's
    order of lag), from 9.5 m at 1 m/s down: it reaches 4 m at the handover rate."""
    law = CalmDescent(1)
    tracker = _tracker()
    for _ in range(20):
        tracker.push(np.zeros(1))
    height, down, accel = 9.5, 1.0, 0.0
    substeps = 10
    while True:
        tracker.push(np.zeros(1))
        out = law.command(_kin([height], [0.0], rel_down_m_s=down), np.zeros((1, 3)), tracker)
        if not law.flew[0]:
            break
        for _ in range(substeps):
            accel += (out[0, 2] - accel) * (DT_S / substeps) / 0.1
            down += accel * DT_S / substeps
            height -= down * DT_S / substeps
    assert height == pytest.approx(4.0, abs=0.2)
    assert down == pytest.approx(law.handover_m_s, abs=0.15), down


def test_a_non_finite_input_never_leaves_as_a_finite_command():
    """The law's vertical command is finite on finite heights and deck; the network's NaN
    (an input the law does not read) stays NaN; a NaN height or deck is not flown finite."""
    law = CalmDescent(3)
    tracker = _tracker(3)
    for _ in range(25):
        tracker.push(np.zeros(3))
        law.command(_kin([9.0, 9.0, 9.0], np.zeros(3)), np.zeros((3, 3)), tracker)
    net = np.zeros((3, 3))
    net[0] = np.nan  # the network's command on a NaN IMU sample
    kin = _kin([9.0, np.nan, 9.0], np.zeros(3))
    tracker.push(np.array([0.0, 0.0, np.nan]))  # a garbage pad position: the deck reads not calm
    out = law.command(kin, net, tracker)
    assert np.isnan(out[0]).all()  # stays NaN for the companion to refuse
    assert np.isnan(out[1, 2])  # no height: no command
    np.testing.assert_array_equal(out[2], net[2])  # handed over to the network
    assert law.handed_over[2]


def test_the_ppo_law_flies_the_descent_law_sends_it_as_its_own_and_resets_it():
    policy = _policy(descent="calm-fast-v1")
    law, alone = PpoGuidance(policy, 2), PpoGuidance(replace(policy, descent="none"), 2)
    assert isinstance(law.descent, CalmDescent) and alone.descent is None
    for step in range(30):
        k = _kin([9.0 - 0.1 * step, 9.0 - 0.1 * step], [0.0, 0.0])
        a, b = law.accel(k, DT_S), alone.accel(k, DT_S)
        np.testing.assert_array_equal(law._sent[:, 0], a)  # what was flown is what it remembers
        if step < 19:  # the network alone
            np.testing.assert_array_equal(a, b)
        elif step == 19:  # the law's first step: its vertical, the network's horizontal
            np.testing.assert_array_equal(a[:, :2], b[:, :2])
            assert (a[:, 2] != b[:, 2]).all()
        else:  # the network remembers the law's commands, so its own differ from then on
            assert law.descent.flew.all()
    law.reset(np.array([0]))
    assert law.descent.flown_steps.tolist() == [0, 11]


def test_the_descent_key_round_trips_and_bad_ones_are_refused(tmp_path):
    policy = _policy(descent="calm-fast-v1")
    back = load_policy(save_policy(tmp_path / "a.npz", policy))
    assert back.descent == "calm-fast-v1" and back.identity.endswith("descent calm-fast-v1")
    path = save_policy(tmp_path / "n.npz", replace(policy, descent="none"))
    with np.load(path) as z:
        assert "descent" not in z.files  # the file format before the key
    assert load_policy(path).descent == "none"
    with pytest.raises(PolicyFileError, match="x.npz: unknown descent law 'fast'"):
        replace(policy, descent="fast", path="x.npz")
    with pytest.raises(ValueError, match="unknown descent law 'fast'"):
        make_descent("fast", 1)
    size = get_layout("deck12-v1").size
    with pytest.raises(PolicyFileError, match="descent law calm-fast-v1 needs a deck_crest layout"):
        Policy(
            "deck12-v1", "tanh", (np.zeros((3, size)),), (np.zeros(3),), np.zeros(size), np.ones(size), 10.0, 1e-8,
            descent="calm-fast-v1",
        )  # fmt: skip


def test_a_file_with_an_entry_this_companion_does_not_know_is_refused(tmp_path):
    """A later key changes how a file flies: flying the file without it would be flying
    another policy, so it is refused, naming the entry."""
    path = save_policy(tmp_path / "a.npz", _policy())
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    np.savez(tmp_path / "later.npz", **data, landing_law=np.array("flare-v9"))
    with pytest.raises(PolicyFileError, match="later.npz: unknown entries landing_law"):
        load_policy(tmp_path / "later.npz")


def test_the_command_sets_the_law_and_takes_it_off(tmp_path, capsys):
    src = save_policy(tmp_path / "in.npz", _policy())
    out = tmp_path / "out.npz"
    assert descent_cli.main(["--policy", str(src), "--out", str(out)]) == 0
    assert load_policy(out).descent == descent_cli.DEFAULT_LAW == "calm-fast-v1+wave-dock-v5"
    assert load_policy(src).descent == "none"
    a, b = load_policy(out), load_policy(src)
    np.testing.assert_array_equal(a.act(np.ones(a.obs_size)), b.act(np.ones(b.obs_size)))  # the network unchanged
    assert descent_cli.main(["--policy", str(out), "--law", "none"]) == 0
    assert load_policy(out).descent == "none"
    (tmp_path / "junk.npz").write_bytes(b"junk")
    assert descent_cli.main(["--policy", str(tmp_path / "junk.npz")]) == 2
    assert "junk.npz" in capsys.readouterr().err
    (tmp_path / "dir").mkdir()
    assert descent_cli.main(["--policy", str(src), "--out", str(tmp_path / "dir")]) == 2  # a write that fails
    assert "dir" in capsys.readouterr().err
    deck = tmp_path / "deck12.npz"
    size = get_layout("deck12-v1").size
    flat = Policy(
        "deck12-v1", "tanh", (np.zeros((3, size)),), (np.zeros(3),), np.zeros(size), np.ones(size), 10.0, 1e-8
    )
    save_policy(deck, flat)
    assert descent_cli.main(["--policy", str(deck)]) == 2
    assert "needs a deck_crest layout" in capsys.readouterr().err


@pytest.mark.slow
def test_the_shipped_network_lands_a_calm_deck_sooner_with_the_law_and_a_rough_one_as_well():
    """On a calm spectral sea (0.3 m significant height: the deck's deviation about 0.07 m)
    the law takes the descent to 4 m and the landings come sooner, as softly. On sea state
    5 it hands over at once, or within a few seconds where a young sea reads calm for its
    first ones: the landings as good as the network's own."""
    shipped = load_policy(SHIPPED_POLICY)
    with_law, without = replace(shipped, descent="calm-fast-v1"), replace(shipped, descent="none")
    for scenario, episodes in (("spectral:0.3,8", 40), ("seastate:5", 40)):
        cfg = scenario_config(scenario)
        flown = []

        def factory(n, flown=flown):
            law = PpoGuidance(with_law, n)
            flown.append(law)
            return law

        a = summarise(run_episodes(factory, cfg, episodes, 0)[0])
        b = summarise(run_episodes(lambda n: PpoGuidance(without, n), cfg, episodes, 0)[0])
        assert a["success_rate"] >= b["success_rate"] - 0.03, (scenario, a, b)
        assert a["v_rel_z"]["mean"] <= b["v_rel_z"]["mean"] + 0.03, (scenario, a["v_rel_z"], b["v_rel_z"])
        seconds = flown[0].descent.flown_steps * DT_S
        if scenario.startswith("spectral"):
            assert a["success_rate"] >= 0.9 and a["ttc"]["mean"] < b["ttc"]["mean"] - 0.2, (a["ttc"], b["ttc"])
            assert (seconds > 1.0).mean() > 0.75 and seconds.mean() > 1.2, seconds  # from about 8 m to 4 m
        else:
            assert seconds.mean() < 1.0 and seconds.max() <= 3.0, seconds
