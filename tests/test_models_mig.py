"""The mode insertion gradient of any cell model (docs/models.md §4, docs/method.md §3): the
Janus swimmer's Jacobian adjoint against finite differences of its simulated cost, the
cost-difference MIG against the paper cell's exact adjoint, the generic Jacobian path on
the paper cell, and the controllers that stay the point cell's."""

from __future__ import annotations

import numpy as np
import pytest
from naive import accel, mode_source

import cyberfree as cf
from cyberfree.controllers import ContinuousMPC, _mig_method, mode_insertion_gradient
from cyberfree.models import JanusSwimmer
from cyberfree.noise import with_noise
from cyberfree.policies import FixedMode, RasterPolicy
from cyberfree.scenario import load_scenario
from cyberfree.simulate import rollout_with


@pytest.fixture(scope="module")
def janus():
    return load_scenario("janus")


@pytest.fixture(scope="module")
def quiet_janus(janus):
    return with_noise(janus, diffusion=0.0, sensor=0.0, rotation=0.0, fail=[])


def janus_states(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.3, 3.7, n), rng.uniform(0.3, 5.7, n),
                            rng.uniform(-np.pi, np.pi, n)])


def far_from_sources(scn, n: int, seed: int, margin: float = 0.6) -> np.ndarray:
    """Paper-cell states away from the sources, slow: no inserted first step is clipped."""
    rng = np.random.default_rng(seed)
    pts = []
    while len(pts) < n:
        p = rng.uniform([0.2, 0.2], [3.8, 5.8])
        if np.hypot(*(scn.source_xy - p).T).min() > margin:
            pts.append(p)
    return np.column_stack([np.array(pts), rng.uniform(-0.1, 0.1, (n, 2))])


# -- (a) the Janus swimmer: the Jacobian adjoint is the derivative of the simulated cost ----

def blended_cost(scn, nominal, states, modes, factor, terminal):
    """Horizon cost when the first step applies ``row_nom + factor·(row_i − row_nom)``.

    The Janus step is affine in its row (u, w), so this is mode i inserted for a duration
    ``factor·dt`` of the first step (the convex combination of the two step maps the
    adjoint differentiates); simulated by the generated rollout, noiseless.
    """
    plan = nominal.plan(scn)
    rows = cf.policies.mode_actuators(scn)
    nom = nominal.actuators(scn, states[:, :2]).astype(int)
    extra = rows[nom] + factor * (rows[modes] - rows[nom])
    acts = np.concatenate([plan.acts, extra])
    from dataclasses import replace

    res = rollout_with(scn, replace(plan, acts=acts), states, steps=scn.horizon_steps,
                       hold=len(plan.acts) + np.arange(len(states)), n_hold=1)
    cost = res.cost
    if not terminal:
        e = res.final - scn.goal_state
        cost = cost - np.einsum("ni,ij,nj->n", e, scn.P1, e)
    return cost


@pytest.mark.parametrize("terminal", [False, True])
@pytest.mark.parametrize("nominal", ["raster", "run", "left"])
def test_janus_jacobian_mig_is_the_derivative_of_the_simulated_cost(
        janus, quiet_janus, nominal, terminal):
    """Central differences in the inserted duration (h = 1e-4·dt): their truncation error
    is O(h²) ≈ 1e-10 and their round-off ε·J/h ≈ 1e-10 (J ≲ 100), so the adjoint must match
    to 1e-6 relative, an exactness check and not an O(dt) one."""
    rng = np.random.default_rng(3)
    policy = {"raster": RasterPolicy(rng.integers(0, 4, (4, 6)), janus.bounds),
              "run": FixedMode(1), "left": FixedMode(2)}[nominal]
    states = janus_states(8, 4)
    d = mode_insertion_gradient(janus, states, nominal=policy, terminal=terminal)
    assert d.shape == (8, janus.n_modes)
    h = 1e-4
    for mode in range(janus.n_modes):
        modes = np.full(len(states), mode)
        plus = blended_cost(quiet_janus, policy, states, modes, h, terminal)
        minus = blended_cost(quiet_janus, policy, states, modes, -h, terminal)
        fd = (plus - minus) / (2 * h * janus.dt)
        assert d[:, mode] == pytest.approx(fd, rel=1e-6, abs=1e-8)
    # the nominal's own mode has no effect, and the derivative is not trivially zero
    nom = policy.actuators(janus, states[:, :2]).astype(int)
    assert np.all(d[np.arange(8), nom] == 0.0)
    assert np.abs(d).max() > 0.1


def test_janus_mig_signs(janus):
    """Below the goal facing it, running helps; facing away it hurts; from σ0 the turns act
    like running (the heading turns only after the first displacement)."""
    g = janus.goal_state
    s = np.array([[g[0], g[1] - 1.0, np.pi / 2], [g[0], g[1] - 1.0, -np.pi / 2]])
    d = mode_insertion_gradient(janus, s)
    assert d[0, 1] < 0 < d[1, 1]
    assert np.array_equal(d[:, 1], d[:, 2]) and np.array_equal(d[:, 1], d[:, 3])


def test_janus_heading_mean_from_sigma0_vanishes(janus):
    """From σ0 the MIG of every mode is linear in (cos θ, sin θ): over antithetic headings
    its mean is zero. So the heading-averaged MIG of Algorithm 1 carries no direction at
    σ0 beyond the sampling error of its K headings (docs/models.md §4)."""
    theta = np.linspace(0.0, np.pi, 7, endpoint=False)
    pos = np.array([[0.5, 0.5], [3.5, 5.5], [2.0, 1.0]])
    heads = np.concatenate([theta, theta + np.pi])
    states = np.column_stack([np.repeat(pos, len(heads), axis=0), np.tile(heads, len(pos))])
    d = mode_insertion_gradient(janus, states).reshape(len(pos), len(heads), -1)
    assert np.abs(d).max() > 0.5
    assert np.abs(d.mean(axis=1)).max() < 1e-12


def test_janus_cost_mig_converges_to_the_jacobian_mig(janus):
    """The cost-difference MIG (the path of a model without a Jacobian) is the secant over
    one whole step: its distance to the derivative halves with dt."""
    states = janus_states(8, 5)
    policy = FixedMode(1)
    errs = []
    for dt in (0.02, 0.01):
        scn = janus.with_changes(dynamics={"dt": dt})
        exact = mode_insertion_gradient(scn, states, nominal=policy, method="jacobian")
        fd = mode_insertion_gradient(scn, states, nominal=policy, method="cost")
        errs.append(np.abs(fd - exact).max())
        assert np.sign(fd[np.abs(exact) > 0.05]).tolist() == np.sign(
            exact[np.abs(exact) > 0.05]).tolist()
    assert errs[0] < 0.02 * np.abs(exact).max()
    assert 0.35 < errs[1] / errs[0] < 0.65


# -- (b) the paper cell: the cost-difference MIG against the exact adjoint ------------------

def test_paper_cost_mig_is_the_adjoint_plus_half_the_curvature(scn):
    """Under the nominal σ0 the horizon cost is quadratic in the inserted duration λ:
    ``J(dt) − J(0) = J'(0)·dt + ½·J''·dt²`` with ``J'' = Σ_k dt·2·gₖᵀQgₖ``,
    ``gₖ = ∂sₖ/∂λ = (k·dt·Δa, Δa)``, so the secant is the exact adjoint plus ``½·J''·dt``:
    O(dt), and exactly that."""
    states = far_from_sources(scn, 8, 1)
    exact = mode_insertion_gradient(scn, states)
    fd = mode_insertion_gradient(scn, states, method="cost")
    dt, H = scn.dt, scn.horizon_steps
    for s, a_row, f_row in zip(states, exact, fd, strict=True):
        for mode in range(scn.n_modes):
            src, w = mode_source(scn, mode)
            da = accel(s[:2], src, w, scn.dynamics.eps)
            curv = sum(dt * 2 * np.concatenate([k * dt * da, da]) @ scn.Q
                       @ np.concatenate([k * dt * da, da]) for k in range(1, H + 1))
            assert f_row[mode] == pytest.approx(a_row[mode] + 0.5 * curv * dt,
                                                rel=1e-7, abs=1e-9)
    assert np.abs(fd - exact).max() > 0  # the secant is not the derivative


def test_paper_cost_mig_converges_with_dt(scn):
    """Under an accelerating nominal (source 3 everywhere) the cost is no longer quadratic;
    the cost-difference MIG still approaches the exact adjoint as O(dt)."""
    states = far_from_sources(scn, 8, 2)
    errs = []
    for dt in (0.02, 0.01):
        s = scn.with_changes(dynamics={"dt": dt})
        exact = mode_insertion_gradient(s, states, nominal=FixedMode(3))
        fd = mode_insertion_gradient(s, states, nominal=FixedMode(3), method="cost")
        errs.append(np.abs(fd - exact).max())
    assert errs[0] < 0.01 * np.abs(exact).max()
    assert 0.35 < errs[1] / errs[0] < 0.65


# -- (c) the generic Jacobian path on the paper cell ----------------------------------------

@pytest.mark.parametrize("terminal", [False, True])
def test_generic_jacobian_mig_of_the_point_cell_is_the_exact_adjoint(scn, terminal):
    """The generated adjoint bound to point_jacobian against the hand-written exact one: the
    same derivative, to round-off, where no inserted first step is clipped (there the
    exact adjoint keeps the unclipped Δa, the Jacobian path the clipped step)."""
    rng = np.random.default_rng(6)
    raster = RasterPolicy(rng.integers(0, scn.n_modes, (4, 6)), scn.bounds)
    states = far_from_sources(scn, 12, 7)
    for nominal in (None, raster, FixedMode(2)):
        exact = mode_insertion_gradient(scn, states, nominal=nominal, terminal=terminal)
        jac = mode_insertion_gradient(scn, states, nominal=nominal, terminal=terminal,
                                      method="jacobian")
        assert np.abs(exact).max() > 0.1
        assert jac == pytest.approx(exact, rel=1e-9, abs=1e-12)


# -- dispatch and the point cell's controllers -----------------------------------------------

class _NoJacobian(JanusSwimmer):
    kind = "janus-without-jacobian"
    jacobian = None


def test_method_resolution(scn, janus):
    assert _mig_method(scn.cell_model, "auto") == "adjoint"
    assert _mig_method(janus.cell_model, "auto") == "jacobian"
    assert _mig_method(_NoJacobian(), "auto") == "cost"
    with pytest.raises(ValueError, match="'adjoint' needs the cell's exact adjoint"):
        mode_insertion_gradient(janus, janus_states(2, 0), method="adjoint")
    with pytest.raises(ValueError, match="needs a model jacobian"):
        _mig_method(_NoJacobian(), "jacobian")
    with pytest.raises(ValueError, match="method must be"):
        mode_insertion_gradient(scn, np.zeros((1, 4)), method="exact")
    with pytest.raises(ValueError, match="modes must be in 0..3"):
        mode_insertion_gradient(janus, janus_states(1, 0), modes=np.array([4]))


def test_point_cell_controllers_refuse_other_models(janus):
    for policy, needle in ((cf.MPC(rule="mig"), "rule 'mig'"),
                           (ContinuousMPC(), "continuous actuation")):
        with pytest.raises(ValueError, match=needle) as err:
            policy.plan(janus)
        assert "\n" not in str(err.value) and "janus" in str(err.value)
    assert cf.MPC().plan(janus).acts.shape == (4, 2)  # the exhaustive MPC runs
