"""The peers' known answers, at tiny sizes: DeePC is the linear MPC on a linear plant with
exact data; the sampling planner on the true model reaches the perfect-model reference;
the NARX model's rows and its controller in the batched closed loop."""

import cvxpy as cp
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.closed_loop import batched_closed_loop
from jaxmpc.costs import economic_cost
from jaxmpc.deepc import DeePC, DeePCSettings, block_hankel, deepc_closed_loop
from jaxmpc.learned_dynamics import (
    NarxSettings,
    fit_narx_record,
    make_learned_dynamics_controller,
    narx_learning_set,
    narx_rollout,
)
from jaxmpc.model_controller import ModelControllerSettings, make_model_controller
from jaxmpc.planner import make_planner
from jaxmpc.optimisers import Search
from jaxmpc.parameterisation import InputProfile
from jaxmpc.plant import simulate, step_plant
from jaxmpc.plants import bailey_cstr
from jaxmpc.surrogates.mlp import MLPTrainSettings

A = np.array([[0.9, 0.2], [0.0, 0.7]])
B = np.array([0.0, 0.5])
C = np.array([1.0, 0.3])


def linear_plant():
    return step_plant(lambda x, u: jnp.asarray(A) @ x + jnp.asarray(B) * u[0],
                      lambda x: jnp.atleast_1d(jnp.asarray(C) @ x), [0.0], [1.0], 1.0, 2, 1)


def linear_mpc(x_k, profile, alpha, input_weight):
    """The model-based linear MPC of the same cost, box and parameterisation (cvxpy)."""
    matrix = profile.matrices()[0]
    p = cp.Variable(matrix.shape[1])
    u = matrix @ p
    x, ys = x_k, []
    for j in range(profile.horizon):
        x = A @ x + B * u[j]
        ys.append(C @ x)
    y = cp.hstack(ys)
    objective = -(cp.sum(y) / profile.horizon + alpha * y[-1])
    objective = objective + input_weight * cp.sum_squares(u - 0.5)
    cp.Problem(cp.Minimize(objective), [p >= 0, p <= 1]).solve(solver="CLARABEL")
    return np.asarray(p.value)


def test_block_hankel_stacks_consecutive_samples():
    w = np.arange(12.0).reshape(6, 2)
    h = block_hankel(w, 3)
    assert h.shape == (6, 4)
    np.testing.assert_array_equal(h[:, 1], w[1:4].reshape(-1))
    with pytest.raises(ValueError, match="shorter than the depth"):
        block_hankel(w, 7)


@pytest.mark.parametrize("knots, kind", [((0, 3, 7), "linear"), ((0, 2, 4, 6), "constant")])
def test_deepc_on_a_linear_plant_decides_as_the_linear_mpc(knots, kind):
    jax.config.update("jax_enable_x64", True)
    plant, rng = linear_plant(), np.random.default_rng(0)
    u_record = rng.uniform(0, 1, (400, 1))
    _, y_record, _ = simulate(plant, jnp.array([0.3, -0.2]), jnp.asarray(u_record))
    profile = InputProfile(8, knots, kind)
    # Exact data, no regularisation, no slack: the fundamental lemma's exact case. The input
    # weight makes the optimum unique (the economic cost alone is linear).
    settings = DeePCSettings(t_ini=4, n_columns=10**6, lambda_g=0.0, lambda_y=float("inf"),
                             input_weight=0.5)
    deepc = DeePC(settings, np.asarray(y_record), u_record, profile, economic_cost(0.3),
                  plant.u_lo, plant.u_hi)
    u_run = rng.uniform(0, 1, (30, 1))
    xs, ys, _ = simulate(plant, jnp.array([1.0, 0.5]), jnp.asarray(u_run))
    for k in (10, 20, 29):
        u, p, ok, _ = deepc.decide(np.asarray(ys[:k + 1]), u_run[:k],
                                   profile.initial_guess(plant.u_lo, plant.u_hi))
        expected = linear_mpc(np.asarray(xs[k]), profile, 0.3, 0.5)
        assert ok
        np.testing.assert_allclose(p.reshape(-1), expected, atol=2e-6)
        np.testing.assert_allclose(u, profile.matrices()[0][0] @ expected, atol=2e-6)


@pytest.mark.parametrize("input_weight, affine", [(0.0, False), (0.3, False), (0.0, True)])
def test_the_condensed_deepc_decides_as_the_full_qp(input_weight, affine):
    # A record of the CSTR (nonlinear: the regularised, inexact case) with an aligned profile.
    jax.config.update("jax_enable_x64", True)
    plant, rng = bailey_cstr(integrator="rk4"), np.random.default_rng(4)
    u_record = rng.uniform(plant.u_lo, plant.u_hi, (600, 1))
    _, y_record, _ = simulate(plant, jnp.array([0.1, 0.08, 0.2]), jnp.asarray(u_record))
    profile = InputProfile(10, (0, 5), "constant", aligned=True)
    decisions, predicted = {}, {}
    for condensed in (False, True):
        settings = DeePCSettings(t_ini=5, n_columns=300, lambda_g=0.1, lambda_y=100.0,
                                 input_weight=input_weight, condensed=condensed,
                                 affine=affine)
        deepc = DeePC(settings, np.asarray(y_record), u_record, profile, economic_cost(0.3),
                      plant.u_lo, plant.u_hi)
        decisions[condensed] = [deepc.decide(np.asarray(y_record[:k + 1]), u_record[:k],
                                             profile.initial_guess(plant.u_lo, plant.u_hi),
                                             phase)[:3] for k, phase in ((100, 0), (300, 3))]
        # The predicted outputs Y_f g (the next linearisation's point): the condensed QP
        # forms them from gains times Y_f, once; the full QP from its solution g.
        phase, k = 3, 300
        u_ini, y_ini = u_record[k - 5:k, 0], np.asarray(y_record[k - 4:k + 1, 0])
        c_y, c_u = np.linspace(-1.0, -0.5, 10), np.linspace(0.1, 0.2, 10)
        predicted[condensed] = deepc._problems[phase].solve(u_ini, y_ini, c_y, c_u)[1]
    for (u_full, p_full, ok_full), (u_fast, p_fast, ok_fast) in zip(*decisions.values()):
        assert ok_full and ok_fast
        np.testing.assert_allclose(p_fast, p_full, atol=1e-5 * float(plant.u_hi[0]))
    np.testing.assert_allclose(predicted[True], predicted[False], rtol=1e-7, atol=1e-9)
    with pytest.raises(ValueError, match="condensed needs lambda_g > 0"):
        DeePCSettings(lambda_g=0.0, condensed=True)


OFFSET = np.array([0.05, -0.1])


def affine_plant():
    """The linear plant with a constant drift and an output offset: x+ = A x + B u + c."""
    return step_plant(lambda x, u: jnp.asarray(A) @ x + jnp.asarray(B) * u[0]
                      + jnp.asarray(OFFSET),
                      lambda x: jnp.atleast_1d(jnp.asarray(C) @ x + 0.2), [0.0], [1.0], 1.0,
                      2, 1)


def affine_mpc(x_k, profile, input_weight):
    """The model-based MPC of the affine plant (cvxpy), cost -mean(y) + input weight."""
    matrix = profile.matrices()[0]
    p = cp.Variable(matrix.shape[1])
    u = matrix @ p
    x, ys = x_k, []
    for j in range(profile.horizon):
        x = A @ x + B * u[j] + OFFSET
        ys.append(C @ x + 0.2)
    objective = -cp.sum(cp.hstack(ys)) / profile.horizon
    objective = objective + input_weight * cp.sum_squares(u - 0.5)
    cp.Problem(cp.Minimize(objective), [p >= 0, p <= 1]).solve(solver="CLARABEL")
    return np.asarray(p.value)


def test_affine_deepc_on_an_affine_plant_decides_as_its_mpc_with_weights_summing_to_one():
    # The fundamental lemma for affine systems: with 1'g = 1 the recorded trajectories span
    # every trajectory of x+ = A x + B u + c exactly (exact data, no regularisation).
    jax.config.update("jax_enable_x64", True)
    plant, rng = affine_plant(), np.random.default_rng(2)
    u_record = rng.uniform(0, 1, (400, 1))
    _, y_record, _ = simulate(plant, jnp.array([0.3, -0.2]), jnp.asarray(u_record))
    profile = InputProfile(8, (0, 3, 7))
    u_run = rng.uniform(0, 1, (30, 1))
    xs, ys, _ = simulate(plant, jnp.array([1.0, 0.5]), jnp.asarray(u_run))
    sums = {}
    for affine in (True, False):
        settings = DeePCSettings(t_ini=4, n_columns=10**6, lambda_g=0.0,
                                 lambda_y=float("inf"), input_weight=0.5, affine=affine)
        deepc = DeePC(settings, np.asarray(y_record), u_record, profile, economic_cost(0.0),
                      plant.u_lo, plant.u_hi)
        for k in (10, 20, 29):
            _, p, ok, _ = deepc.decide(np.asarray(ys[:k + 1]), u_run[:k],
                                       profile.initial_guess(plant.u_lo, plant.u_hi))
            assert ok
            np.testing.assert_allclose(p.reshape(-1), affine_mpc(np.asarray(xs[k]), profile,
                                                                 0.5), atol=2e-6)
        # Regularised, the ridge on g shrinks the weights; the constraint holds their sum.
        ridge = DeePC(DeePCSettings(t_ini=4, n_columns=10**6, lambda_g=1.0, lambda_y=1e3,
                                    affine=affine), np.asarray(y_record), u_record, profile,
                      economic_cost(0.0), plant.u_lo, plant.u_hi)
        assert ridge.decide(np.asarray(ys[:21]), u_run[:20],
                            profile.initial_guess(plant.u_lo, plant.u_hi))[2]
        sums[affine] = float(np.sum(ridge._problems[0].g.value))
    assert sums[True] == pytest.approx(1.0, abs=1e-6)
    assert abs(sums[False] - 1.0) > 1e-3, sums  # the constraint is what holds it at one


@pytest.mark.parametrize("affine", [False, True])
def test_the_condensed_box_qp_by_bvls_decides_as_clarabel(affine):
    """scipy's BVLS on the condensed box QP (an exact active-set method, no cvxpy) reaches the
    interior-point solver's plan: decisions with three linearisations, inside the box, and
    plans pushed onto its faces."""
    jax.config.update("jax_enable_x64", True)
    plant, rng = bailey_cstr(integrator="rk4"), np.random.default_rng(5)
    u_record = rng.uniform(plant.u_lo, plant.u_hi, (600, 1))
    _, y_record, _ = simulate(plant, jnp.array([0.1, 0.08, 0.2]), jnp.asarray(u_record))
    profile = InputProfile(10, (0, 5), "constant", aligned=True)
    plans, active = {}, []
    for solver in ("CLARABEL", "BVLS"):
        settings = DeePCSettings(t_ini=5, n_columns=300, lambda_g=0.1, lambda_y=100.0,
                                 condensed=True, affine=affine, solver=solver,
                                 n_linearisations=3, input_weight=0.005)
        deepc = DeePC(settings, np.asarray(y_record), u_record, profile, economic_cost(0.3),
                      plant.u_lo, plant.u_hi)
        plans[solver] = []
        for k, phase in ((100, 0), (300, 3), (450, 1)):
            _, p, ok, _ = deepc.decide(np.asarray(y_record[:k + 1]), u_record[:k],
                                       profile.initial_guess(plant.u_lo, plant.u_hi), phase)
            assert ok
            plans[solver].append(p)
        # An input cost that pushes the first block to the upper bound, the second to the
        # lower one, and leaves the rest to the prediction: a plan on the box's faces.
        u_ini, y_ini = u_record[295:300, 0], np.asarray(y_record[296:301, 0])
        for push in (-1.0, 1.0):
            c_u = np.r_[np.full(5, push * 10.0), np.zeros(5)]
            p, _ = deepc._problems[0].solve(u_ini, y_ini, np.full(10, -0.1), c_u)
            plans[solver].append(p.reshape(-1, 1))
    np.testing.assert_allclose(np.concatenate(plans["BVLS"]),
                               np.concatenate(plans["CLARABEL"]), atol=1e-6)
    at_bound = np.isclose(np.concatenate(plans["BVLS"]), plant.u_lo[0]) | np.isclose(
        np.concatenate(plans["BVLS"]), plant.u_hi[0])
    assert at_bound.sum() >= 2 and not at_bound.all()  # both kinds of knot are checked
    with pytest.raises(ValueError, match="condensed box QP"):
        DeePCSettings(solver="BVLS", condensed=False)


def test_the_condensed_kkt_by_woodbury_equals_the_dense_solve():
    from jaxmpc.deepc import condensed_kkt

    rng = np.random.default_rng(3)
    u_p, y_p, u_f, y_f = (rng.normal(size=shape) for shape in
                          ((4, 60), (4, 60), (6, 60), (6, 60)))
    for affine in (False, True):
        s = DeePCSettings(t_ini=4, lambda_g=0.3, lambda_y=50.0, condensed=True, affine=affine)
        kkt = condensed_kkt(s, u_p, y_p, u_f, y_f)
        hessian = 2 * (s.lambda_g * np.eye(60) + s.lambda_y * y_p.T @ y_p)
        rows = [u_p, u_f] + ([np.ones((1, 60))] if affine else [])
        a = np.concatenate(rows)
        h_inv = np.linalg.inv(hessian)
        gain = h_inv @ a.T @ np.linalg.inv(a @ h_inv @ a.T)
        e = (gain @ a - np.eye(60)) @ h_inv
        np.testing.assert_allclose(kkt.gain_u, gain[:, :4], atol=1e-10)
        np.testing.assert_allclose(kkt.gain_plan, gain[:, 4:10], atol=1e-10)
        np.testing.assert_allclose(kkt.g_one, gain[:, 10] if affine else 0.0, atol=1e-10)
        np.testing.assert_allclose(kkt.e_c, e @ y_f.T, atol=1e-10)
        np.testing.assert_allclose(kkt.e_y, -2 * s.lambda_y * e @ y_p.T, atol=1e-10)
        x = rng.normal(size=(60, 3))
        np.testing.assert_allclose(kkt.hessian(x), hessian @ x, atol=1e-10)


def test_deepc_closed_loop_runs_from_the_warm_up_and_bad_settings_name_themselves():
    plant, rng = linear_plant(), np.random.default_rng(1)
    u_record = rng.uniform(0, 1, (200, 1))
    _, y_record, _ = simulate(plant, jnp.zeros(2), jnp.asarray(u_record))
    profile = InputProfile(6, (0, 5))
    deepc = DeePC(DeePCSettings(t_ini=3, n_columns=100), np.asarray(y_record), u_record,
                  profile, economic_cost(), plant.u_lo, plant.u_hi)
    warm = rng.uniform(0, 1, (2, 6, 1))
    run = deepc_closed_loop(plant, deepc, jnp.array([[0.0, 0.0], [1.0, -1.0]]), warm, 14)
    assert run["y"].shape == (2, 14, 1) and run["u"].shape == (2, 14, 1)
    np.testing.assert_array_equal(run["u"][:, :6], warm)
    assert np.all((run["u"] >= 0) & (run["u"] <= 1)) and run["failed"].sum() == 0
    assert run["decision_s"].shape == (2 * 8,)
    for field, value in (("t_ini", 0), ("n_columns", 0), ("lambda_g", -1.0),
                         ("lambda_y", 0.0), ("solver", "NOPE")):
        with pytest.raises(ValueError, match=field if field != "solver" else "solver"):
            DeePCSettings(**{field: value})


def test_the_sampling_planners_on_the_true_model_reach_the_perfect_model_reference():
    jax.config.update("jax_enable_x64", True)
    plant = bailey_cstr(integrator="rk4")
    profile = InputProfile(15, (0, 5))
    cost = economic_cost(0.3)
    gradient = make_model_controller(ModelControllerSettings(profile, Search(
        "gradient", n_starts=3, gradient_steps=15, gradient_learning_rate=0.1)), plant, cost)
    samplers = {name: make_model_controller(ModelControllerSettings(profile, Search(
        name, n_starts=1, n_iterations=6, n_samples=16)), plant, cost)
        for name in ("mppi", "cem")}
    x0s = jnp.array([[0.1, 0.08, 0.2], [0.05, 0.05, 0.1]])
    warmup = jnp.full((2, 15, 1), 0.25)
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    means = {}
    for name, controller in (("gradient", gradient), *samplers.items()):
        result = batched_closed_loop(plant, controller, 75)(None, x0s, warmup, keys)
        assert np.all(np.asarray(result.plant_status) == 0)
        means[name] = np.asarray(result.y)[:, 45:, 0].mean(axis=1)
    # Within its sampling noise of the reference, state by state.
    for name in samplers:
        np.testing.assert_allclose(means[name], means["gradient"], rtol=0.01, err_msg=name)


@pytest.mark.slow  # a fit and a closed loop: keeps the default suite under 10 min
def test_narx_rows_and_a_rollout_of_a_fitted_linear_model():
    jax.config.update("jax_enable_x64", True)
    y = np.arange(10.0)[:, None] ** 2
    u = -np.arange(10.0)[:, None]
    features, labels, ks = narx_learning_set(y, u, 2, 3)
    # Row 0 is k = 2: y[1..2], u[0..2] -> y[3] - y[2].
    np.testing.assert_array_equal(features[0], [1, 4, 0, -1, -2])
    assert labels[0, 0] == 9 - 4 and features.shape == (7, 5)

    plant, rng = linear_plant(), np.random.default_rng(2)
    u_record = rng.uniform(0, 1, (3000, 1))
    _, y_record, _ = simulate(plant, jnp.zeros(2), jnp.asarray(u_record))
    narx = NarxSettings(2, 2, mlp=MLPTrainSettings(widths=(32, 32), max_epochs=100,
                                                   n_members=2, spread_weight=0.0))
    params = fit_narx_record(np.asarray(y_record), u_record, narx)
    u_test = rng.uniform(0, 1, (40, 1))
    _, y_test, _ = simulate(plant, jnp.array([0.5, 0.3]), jnp.asarray(u_test))
    # From k = 20, ten samples ahead under the inputs that were applied.
    # y_hist = y[19..20], u_hist = u[19], u_future = u[20..29] -> y[21..30].
    predicted = narx_rollout(params, jnp.asarray(y_test[19:21]), jnp.asarray(u_test[19:20]),
                             jnp.asarray(u_test[20:30]))
    np.testing.assert_allclose(predicted[:, 0], y_test[21:31, 0], atol=0.02)

    profile = InputProfile(10, (0, 9))
    controller = make_learned_dynamics_controller(
        narx, make_planner(profile, Search("mppi", n_starts=2, n_iterations=3, n_samples=8),
                           plant.u_lo, plant.u_hi), economic_cost(), 1)
    run = batched_closed_loop(plant, controller, 25)
    x0s = jnp.array([[0.0, 0.0], [1.0, 0.5]])
    warm = jnp.full((2, 10, 1), 0.5)
    result = run(params, x0s, warm, jax.random.split(jax.random.PRNGKey(0), 2))
    assert np.asarray(result.u).shape == (2, 25, 1)
    assert np.all(np.asarray(result.n_evals)[:, 10:] == 2 * (1 + 3 * 8))  # counted
    # The economic cost rewards a high output, which a high input brings: the plan goes up.
    assert float(np.asarray(result.u)[:, 15:].mean()) > 0.8
    with pytest.raises(ValueError, match="lags"):
        make_learned_dynamics_controller(
            NarxSettings(20, 2), make_planner(profile, Search("mppi"), plant.u_lo, plant.u_hi),
            economic_cost(), 1)



def test_the_side_by_side_counts_evaluations_as_the_searches_do():
    from benchmarks.peers.common import evaluations_per_decision, mppi_search

    ours = Search("gradient", n_starts=2, gradient_steps=40)
    assert evaluations_per_decision(ours, 20) == 2 * 41  # value + gradient, each step
    # Torczon: every iteration evaluates the n reflected (or expanded) vertices twice.
    counts = [evaluations_per_decision(Search("torczon", n_iterations=k), 3) for k in (4, 5)]
    assert counts[1] - counts[0] == 2 * 3
    # The learned-dynamics planner gets ours' budget (x1) and at most x4 of it.
    assert evaluations_per_decision(mppi_search(ours, 82, 1), 20) == 82
    x4 = mppi_search(ours, 82, 4)  # per start 1 + iterations x samples, never above 4 x 82
    assert 4 * 82 - 8 < x4.n_starts * (1 + x4.n_iterations * x4.n_samples) <= 4 * 82



#: A tiny chemostat study scored by its productivity (``metric = "value"``), as the side by
#: side's chemostat is: a seeded run's config has no [study], so the metric must travel.
TINY_STUDY = """
name = "tiny_peers"
[plant]
name = "chemostat"
[cost]
factory = "jaxmpc.plants.chemostat:productivity_cost"
[excitation]
n_samples = 2500
max_duration = 30
[features]
horizon = 12
[surrogate]
kind = "forest"
[surrogate.forest]
n_estimators = 4
max_leaf_nodes = 100
spread_weight = 1.0
[controller.profile]
knots = [0, 11]
[controller.search]
n_iterations = 5
[closed_loop]
t_final = 4.0
[study]
data_seeds = [3]
spec_states = false
n_random_states = 2
t_final = 4.0
windows = [[2.0, 4.0]]
metric = "value"
"""



def test_the_narx_cost_of_each_window_is_its_rollout_scored_looped_or_vmapped():
    from benchmarks.peers.prediction import narx_costs
    from benchmarks.peers.common import NARX

    rng = np.random.default_rng(3)
    y, u = rng.uniform(size=(120, 1)), rng.uniform(size=(120, 1))
    params = fit_narx_record(y, u, NarxSettings(NARX.y_lags, NARX.u_lags, mlp=MLPTrainSettings(
        widths=(4,), max_epochs=2, n_members=2, batch_size=16)))
    cost, horizon, ks = economic_cost(0.3), 10, np.array([5, 40, 100])
    vmapped = narx_costs(params, cost, y, u, ks, horizon)
    p, q = NARX.y_lags, NARX.u_lags
    looped = [float(cost(narx_rollout(params, y[k - p + 1:k + 1], u[k - q + 1:k],
                                      u[k:k + horizon]), u[k:k + horizon])) for k in ks]
    np.testing.assert_allclose(vmapped, looped, rtol=1e-5)


def test_member_propagation_scores_each_members_rollout_and_the_mean_of_their_costs():
    from jaxmpc.learned_dynamics import member_rollouts

    jax.config.update("jax_enable_x64", True)
    rng = np.random.default_rng(5)
    y, u = rng.uniform(size=(200, 2)), rng.uniform(size=(200, 1))
    mlp = MLPTrainSettings(widths=(8,), max_epochs=3, n_members=3, batch_size=16)
    params = fit_narx_record(y, u, NarxSettings(3, 2, mlp=mlp))
    y_hist, u_hist, u_future = (jnp.asarray(a) for a in (y[7:10], u[9:10], u[10:20]))
    rollouts = member_rollouts(params, y_hist, u_hist, u_future)
    assert rollouts.shape == (3, 10, 2)
    for m in range(3):  # looped: each member's ensemble of one, rolled out alone
        alone = tuple(p.replace(weights=jax.tree_util.tree_map(lambda a: a[m:m + 1],
                                                               p.weights)) for p in params)
        np.testing.assert_allclose(rollouts[m], narx_rollout(alone, y_hist, u_hist, u_future),
                                   rtol=1e-6, atol=1e-9)
    assert not np.allclose(rollouts[0], rollouts[1])  # the members differ
    profile = InputProfile(10, (0, 9))
    cost = lambda y, u: -jnp.mean(y[:, 0] * y[:, 1])  # noqa: E731 (nonlinear in y)
    controllers = {propagation: make_learned_dynamics_controller(
        NarxSettings(3, 2, propagation=propagation, mlp=mlp),
        make_planner(profile, Search("cem", n_samples=8, n_elites=2), [0.0], [1.0]), cost, 2)
        for propagation in ("mean", "members")}
    args = (params, y_hist, u_hist, 0)
    x = jnp.array([0.3, 0.7])
    u_plan = controllers["members"].planner.inputs(x, 0)
    expected = np.mean([float(cost(r, u_plan)) for r in member_rollouts(params, y_hist, u_hist,
                                                                       u_plan)])
    assert float(controllers["members"].objective(x, args)) == pytest.approx(expected, rel=1e-9)
    mean_cost = float(cost(narx_rollout(params, y_hist, u_hist, u_plan), u_plan))
    assert float(controllers["mean"].objective(x, args)) == pytest.approx(mean_cost, rel=1e-9)
    assert mean_cost != pytest.approx(expected, rel=1e-6)
    with pytest.raises(ValueError, match="propagation"):
        NarxSettings(propagation="particles")


def test_prediction_errors_are_not_dominated_by_a_runaway_rollout():
    from benchmarks.peers.prediction import prediction_errors

    truth = np.linspace(-1.0, 1.0, 100)
    predicted = truth + 0.01
    predicted[:3] = [1e9, np.inf, np.nan]  # three windows whose rollout ran away
    errors = prediction_errors(truth, predicted)
    assert errors["median_abs_error"] == pytest.approx(0.01)
    assert errors["share_beyond_std"] == pytest.approx(0.03)
    assert errors["n_nonfinite"] == 2 and errors["mae"] > 1e6  # the mean is dominated


@pytest.mark.slow  # ours, DeePC and the learned dynamics timed side by side at tiny sizes
def test_the_timing_run_times_every_method_through_the_librarys_controllers(tmp_path):
    import json

    from benchmarks.peers import timing

    config_path = tmp_path / "tiny_peers.toml"
    config_path.write_text(TINY_STUDY)
    timed = tmp_path / "timing.json"
    assert timing.main(["--config", str(config_path), "--seed", "3", "--states", "2",
                        "--rounds", "2", "--deepc-lambdas", "10", "1e4",
                        "--deepc-linearisations", "2", "--out", str(timed)]) == 0
    rows = json.loads(timed.read_text())["methods"]
    assert set(rows) == {"ours", "deepc", "learned_dynamics x1"}
    assert all(len(r["ms_per_decision"]) == 2 and r["median_ms"] > 0 for r in rows.values())
