"""Algorithm 1 (docs/method.md §6): the update rule by hand, the accept/stop rules, determinism, the
chattering policy, the on-disk cache, and the quality bar on the paper's defaults."""

from __future__ import annotations

import numpy as np
import pytest

from cyberfree.controllers import mode_insertion_gradient
from cyberfree.metrics import evaluate, ideal_reference
from cyberfree.policies import FixedMode, RasterPolicy, load_policy
from cyberfree.simulate import initial_conditions, rollout, rollout_with
from cyberfree.synthesis import line_search as LS
from cyberfree.synthesis.chattering import chattering_policy, hold_then_follow_costs
from cyberfree.synthesis.line_search import (
    StopReason,
    actuation_first,
    actuation_first_cached,
    store_cached,
    switch_cells,
)

ISSUE_ITERATE_KEYS = {"k", "gamma", "mean_cost", "entropy_nats", "kl_nats",
                      "mean_final_distance", "nodes"}


@pytest.fixture(scope="module")
def small(cache):
    from cyberfree import paper_scenario

    return paper_scenario().with_changes(montecarlo={"n_eval": 150, "n_line_search": 60})


@pytest.fixture(scope="module")
def tiny_run(small):
    """Algorithm 1 on a 4 x 6 raster."""
    return actuation_first(small, resolution=(4, 6))


@pytest.fixture(scope="module")
def run(small):
    """Algorithm 1 on a 10 x 15 raster."""
    return actuation_first(small, resolution=(10, 15))


def test_null_policy_has_zero_entropy(small, run):
    first = run.iterates[0]
    assert first.k == 0 and first.gamma is None
    assert first.entropy_nats == 0.0 and first.nodes == 1 and first.switched == 0
    assert np.all(first.policy.modes == 0)
    ev = evaluate(small, FixedMode(0), reference="mpc")
    assert ev.entropy_nats == 0.0 and ev.entropy.nodes == 1
    assert first.kl_nats == pytest.approx(ev.kl_nats)


def test_switch_rule():
    modes = np.array([0, 0, 2, 2])
    d = np.array([[0.0, -3.0, -1.0], [0.0, -0.5, 0.2], [1.0, -2.0, 0.0], [0.5, 0.5, 0.0]])
    assert switch_cells(modes, d, 0.2).tolist() == [0, 0, 2, 2]   # −γ·d_min ≤ 1 everywhere
    assert switch_cells(modes, d, 0.6).tolist() == [1, 0, 1, 2]   # 1.8 > 1, 1.2 > 1
    assert switch_cells(modes, d, 3.0).tolist() == [1, 1, 1, 2]   # the pointwise argmin


def test_one_iteration_by_hand(small, tiny_run):
    """Iteration 1 recomputed from its definition: MIG at rest at every cell centre, the
    γ ladder from γ₀ doubling, the first γ whose policy lowers J by ε_J."""
    null = RasterPolicy.null(small, (4, 6))
    centres = null.cell_centres()
    starts = initial_conditions(small, small.montecarlo.n_line_search, small.seeds.line_search)
    J0 = rollout(small, null, starts).cost.mean()
    d = np.empty((4, 6, small.n_sources + 1))
    for i in range(4):
        for j in range(6):
            s = np.array([[*centres[i, j], 0.0, 0.0]])
            d[i, j] = mode_insertion_gradient(small, s, nominal=null)[0]
    assert np.allclose(d, tiny_run.iterates[0].mig)
    assert np.allclose(d[..., 0], 0.0)  # no change relative to the nominal σ0 itself
    gamma, found = 1e-3, None
    while gamma <= 1e6:
        modes = np.zeros((4, 6), np.int32)
        for i in range(4):
            for j in range(6):
                best = int(np.argmin(d[i, j]))
                if -gamma * d[i, j, best] > 1.0:
                    modes[i, j] = best
        J = rollout(small, RasterPolicy(modes, small.bounds), starts).cost.mean()
        if J <= J0 - 10.0:
            found = (gamma, modes, J)
            break
        gamma *= 2.0
    assert found is not None, "a tiny raster from the null policy must find a descent step"
    it1 = tiny_run.iterates[1]
    assert it1.gamma == pytest.approx(found[0])
    assert np.array_equal(it1.policy.modes, found[1])
    assert it1.mean_cost == pytest.approx(found[2])
    assert tiny_run.iterates[0].mean_cost == pytest.approx(J0)


@pytest.mark.parametrize("name", ["tiny_run", "run"])
def test_every_accepted_step_obeys_the_rules(name, request):
    res = request.getfixturevalue(name)
    eps_h, eps_j = res.parameters["eps_h"], res.parameters["eps_j"]
    assert len(res.iterates) >= 2
    for prev, cur in zip(res.iterates, res.iterates[1:], strict=False):
        assert cur.k == prev.k + 1
        assert cur.mean_cost <= prev.mean_cost - eps_j
        assert cur.entropy_nats < prev.entropy_nats + eps_h
        assert cur.switched == int((cur.policy.modes != prev.policy.modes).sum()) > 0
    if res.stop_reason is StopReason.COMPLEXITY:
        last = res.iterates[-1]
        assert res.rejected.entropy_nats >= last.entropy_nats + eps_h
        assert res.rejected.mean_cost <= last.mean_cost - eps_j
    assert res.final is res.iterates[-1].policy


def test_stop_rules(small):
    jump = actuation_first(small, resolution=(10, 15), eps_h=1e-6)
    assert jump.stop_reason is StopReason.COMPLEXITY
    assert len(jump.iterates) == 1 and jump.rejected is not None
    assert jump.rejected.entropy_nats > 0 and np.all(jump.final.modes == 0)
    stuck = actuation_first(small, resolution=(10, 15), eps_j=1e9)
    assert stuck.stop_reason is StopReason.NO_DECREASE and len(stuck.iterates) == 1
    capped = actuation_first(small, resolution=(10, 15), max_iter=1)
    assert capped.stop_reason is StopReason.MAX_ITER and len(capped.iterates) == 2
    assert all(isinstance(r.value, str) and r.value for r in StopReason)


def test_deterministic(small, run):
    again = actuation_first(small, resolution=(10, 15))
    assert again.to_dict(detail=True) == run.to_dict(detail=True)
    for a, b in zip(again.iterates, run.iterates, strict=True):
        assert np.array_equal(a.policy.modes, b.policy.modes)


def test_start_policy_and_progress(small, run):
    lines: list[str] = []
    res = actuation_first(small, start=run.iterates[1].policy, resolution=None, max_iter=1,
                          progress=lines.append)
    assert np.array_equal(res.iterates[0].policy.modes, run.iterates[1].policy.modes)
    assert res.iterates[0].mean_cost == pytest.approx(run.iterates[1].mean_cost)
    assert lines and lines[0].startswith("k=0") and any("gamma=" in s for s in lines)
    with pytest.raises(ValueError):
        actuation_first(small, eps_h=0)


def test_result_json_shape(run):
    data = run.to_dict()
    assert set(data) == {"iterations", "stop_reason"}
    assert all(set(row) == ISSUE_ITERATE_KEYS for row in data["iterations"])
    assert data["iterations"][0]["k"] == 0 and data["iterations"][0]["gamma"] is None
    assert data["stop_reason"] == run.stop_reason.value


def test_saved_policy_evaluates_identically(small, run, tmp_path):
    run.final.save(tmp_path / "policy.npz")
    loaded = load_policy(tmp_path / "policy.npz")
    assert np.array_equal(loaded.modes, run.final.modes)
    a = evaluate(small, run.final, reference="mpc")
    b = evaluate(small, loaded, reference="mpc")
    assert (a.mean_cost, a.kl_nats, a.entropy_nats, a.mean_final_distance) == (
        b.mean_cost, b.kl_nats, b.entropy_nats, b.mean_final_distance)
    fin = run.final_iterate
    assert (fin.eval_cost, fin.kl_nats, fin.entropy_nats) == (a.mean_cost, a.kl_nats,
                                                             a.entropy_nats)


def test_cache_round_trip(small, run, cache):
    LS._MEMO.clear()
    store_cached(small, run, resolution=(10, 15))
    assert actuation_first_cached(small, resolution=(10, 15), eps_h=1.25) is run  # same key
    LS._MEMO.clear()
    loaded = actuation_first_cached(small, resolution=(10, 15))  # from disk, no recompute
    assert loaded is not run and not loaded.has_trajectories
    assert loaded.to_dict(detail=True) == run.to_dict(detail=True)
    assert np.array_equal(loaded.final.modes, run.final.modes)
    assert np.array_equal(loaded.profile.mig, run.profile.mig)
    files = list(cache.glob(f"actuation-first-{small.fingerprint}-*.npz"))
    assert files
    # a run that stopped on complexity keeps its rejected candidate through the cache
    jump = actuation_first_cached(small, resolution=(10, 15), eps_h=1e-6)
    LS._MEMO.clear()
    back = actuation_first_cached(small, resolution=(10, 15), eps_h=1e-6)
    assert back.stop_reason is StopReason.COMPLEXITY and back.rejected is not None
    assert back.to_dict(detail=True) == jump.to_dict(detail=True)
    LS._MEMO.clear()


def test_hold_then_follow_matches_one_rollout(small, run):
    starts = initial_conditions(small, 70, 9)
    starts[:, 2:] = np.random.default_rng(0).uniform(-0.4, 0.4, (70, 2))
    modes = np.arange(70) % (small.n_sources + 1)
    split = hold_then_follow_costs(small, run.final, starts, modes)
    whole = rollout_with(small, run.final, starts, hold=modes, n_hold=small.horizon_steps).cost
    assert np.allclose(split, whole, rtol=1e-12, atol=1e-9)


def test_chattering_is_more_complex_than_the_result(small, run):
    chat = chattering_policy(small, run.final, resolution=(40, 60))
    fin = run.final_iterate
    assert chat.policy.shape == (40, 60)
    assert chat.nodes > 5 * fin.nodes and chat.entropy_nats > fin.entropy_nats
    again = chattering_policy(small, run.final, resolution=(40, 60))
    assert np.array_equal(chat.policy.modes, again.policy.modes)
    # the chosen mode minimises the hold-then-follow cost of its cell
    assert np.array_equal(chat.policy.modes, np.argmin(chat.costs, axis=-1))
    assert set(chat.to_dict()) == {"entropy_nats", "nodes", "kl_nats", "mean_final_distance"}


def test_quality_bar_on_the_paper_defaults(scn, cache):
    """The quality bar of the default run: J < 0.8 x null's, modest regions, KL well down."""
    res = actuation_first(scn)
    null, fin = res.iterates[0], res.final_iterate
    mpc = ideal_reference(scn, "mpc")
    assert len(res.iterates) >= 4
    assert fin.eval_cost < 0.8 * null.eval_cost and fin.mean_cost < 0.8 * null.mean_cost
    assert fin.eval_cost > mpc.mean_cost  # near, not below, the ideal controller
    assert fin.nodes <= 30
    assert fin.kl_nats < null.kl_nats / 4
    assert 0.5 < fin.entropy_nats < 5.0
