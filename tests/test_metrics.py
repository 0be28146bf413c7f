"""Graph entropy and K-L divergence: properties and evaluation of designs (docs/method.md §5)."""

import numpy as np
import pytest

import cyberfree as cf
from cyberfree.metrics import raster_components


def test_single_node_has_zero_entropy():
    h = cf.transition_entropy(np.zeros((5, 10), int))
    assert h.nats == 0.0 and h.nodes == 1 and h.edges == 0


def test_entropy_by_hand_and_nonnegative():
    # sequences 0→1 and 1→1: pairs (0,1), (1,1) equally likely → h = log 2
    h = cf.transition_entropy(np.array([[0, 1], [1, 1]]))
    assert h.nats == pytest.approx(np.log(2)) and h.bits == pytest.approx(1.0)
    assert h.edges == 1
    rng = np.random.default_rng(0)
    for _ in range(20):
        labels = rng.integers(0, rng.integers(1, 9), (4, 12))
        assert cf.transition_entropy(labels).nats >= 0


def test_entropy_grows_with_regions(scn):
    starts = cf.initial_conditions(scn, 200, 0)
    hs = []
    for k in (1, 2, 4, 8):
        pol = cf.RasterPolicy((np.arange(k)[:, None] % 2 + 1) * np.ones((k, 1), int),
                              scn.bounds)
        res = cf.rollout(scn, pol, starts, record=True)
        hs.append(cf.graph_entropy(pol, scn, res.positions).nats)
    assert hs[0] == 0.0
    assert all(a < b for a, b in zip(hs, hs[1:], strict=False))


def test_raster_components_four_connected():
    modes = np.array([[1, 0], [0, 1]])  # diagonal cells touch only at corners
    labels, n = raster_components(modes)
    assert n == 4 and len(np.unique(labels)) == 4


def test_kl_properties():
    rng = np.random.default_rng(1)
    p = rng.integers(0, 50, (40, 60))
    q = rng.integers(0, 50, (40, 60))
    assert cf.kl_divergence(p, p) == 0.0
    assert cf.kl_divergence(p, q) > 0
    with pytest.raises(ValueError, match="shape"):
        cf.kl_divergence(p, q[:10])


def test_evaluation_of_ideal_and_null(scn):
    small = scn.with_changes(montecarlo={"n_eval": 100})
    ref = cf.ideal_reference(small, "mpc")
    ideal = cf.evaluate(small, cf.MPC(), reference=ref)
    null = cf.evaluate(small, cf.FixedMode(0), reference=ref)
    assert ideal.kl_nats == 0.0 and ideal.entropy is None
    assert null.entropy_nats == 0.0 and null.kl_nats > 1.0
    assert ideal.mean_cost < null.mean_cost
    assert ideal.mean_cost == pytest.approx(ref.mean_cost)
    again = cf.evaluate(small, cf.FixedMode(0), reference=ref)
    assert again.mean_cost == null.mean_cost and again.kl_nats == null.kl_nats


def test_batched_kl_is_the_one_histogram_kl_row_by_row():
    from cyberfree.metrics import kl_divergence, kl_divergences

    rng = np.random.default_rng(3)
    p = rng.poisson(2.0, (12, 8)).astype(float)
    q = rng.poisson(0.5, (40, 12, 8)).astype(float)
    q[0] = p  # KL(P‖P) = 0
    batch = kl_divergences(p, q, 1e-6)
    assert batch[0] == 0.0
    assert list(batch) == [kl_divergence(p, row, 1e-6) for row in q]
    with pytest.raises(ValueError, match="differ in shape"):
        kl_divergences(p, q[:, :6])
    assert kl_divergences(p, q[:0]).shape == (0,)
