"""The peers' known answers, at tiny sizes: DeePC is the linear MPC on a linear plant with
exact data; the sampling planner on the true model reaches the perfect-model reference;
the NARX model's rows and its controller in the batched closed loop."""

import cvxpy as cp
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks.peers.deepc import DeePC, DeePCSettings, block_hankel, deepc_closed_loop
from benchmarks.peers.learned_dynamics import (
    NarxSettings,
    fit_narx,
    make_learned_dynamics_controller,
    narx_learning_set,
    narx_rollout,
)
from jaxmpc.closed_loop import batched_closed_loop
from jaxmpc.costs import economic_cost
from jaxmpc.model_controller import (
    ModelControllerSettings,
    batched_model_closed_loop,
    make_model_controller,
)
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


@pytest.mark.parametrize("input_weight", [0.0, 0.3])
def test_the_condensed_deepc_decides_as_the_full_qp(input_weight):
    # A record of the CSTR (nonlinear: the regularised, inexact case) with an aligned profile.
    jax.config.update("jax_enable_x64", True)
    plant, rng = bailey_cstr(integrator="rk4"), np.random.default_rng(4)
    u_record = rng.uniform(plant.u_lo, plant.u_hi, (600, 1))
    _, y_record, _ = simulate(plant, jnp.array([0.1, 0.08, 0.2]), jnp.asarray(u_record))
    profile = InputProfile(10, (0, 5), "constant", aligned=True)
    decisions = {}
    for condensed in (False, True):
        settings = DeePCSettings(t_ini=5, n_columns=300, lambda_g=0.1, lambda_y=100.0,
                                 input_weight=input_weight, condensed=condensed)
        deepc = DeePC(settings, np.asarray(y_record), u_record, profile, economic_cost(0.3),
                      plant.u_lo, plant.u_hi)
        decisions[condensed] = [deepc.decide(np.asarray(y_record[:k + 1]), u_record[:k],
                                             profile.initial_guess(plant.u_lo, plant.u_hi),
                                             phase)[:3] for k, phase in ((100, 0), (300, 3))]
    for (u_full, p_full, ok_full), (u_fast, p_fast, ok_fast) in zip(*decisions.values()):
        assert ok_full and ok_fast
        np.testing.assert_allclose(p_fast, p_full, atol=1e-5 * float(plant.u_hi[0]))
    with pytest.raises(ValueError, match="condensed needs lambda_g > 0"):
        DeePCSettings(lambda_g=0.0, condensed=True)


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


def test_the_sampling_planner_on_the_true_model_reaches_the_perfect_model_reference():
    jax.config.update("jax_enable_x64", True)
    plant = bailey_cstr(integrator="rk4")
    profile = InputProfile(15, (0, 5))
    cost = economic_cost(0.3)
    gradient = make_model_controller(ModelControllerSettings(profile, Search(
        "gradient", n_starts=3, gradient_steps=15, gradient_learning_rate=0.1)), plant, cost)
    mppi = make_model_controller(ModelControllerSettings(profile, Search(
        "mppi", n_starts=1, n_iterations=6, n_samples=16)), plant, cost)
    x0s = jnp.array([[0.1, 0.08, 0.2], [0.05, 0.05, 0.1]])
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    means = {}
    for name, controller in (("gradient", gradient), ("mppi", mppi)):
        _, ys, us, _, status = batched_model_closed_loop(plant, controller, 60)(x0s, keys)
        assert np.all(np.asarray(status) == 0)
        means[name] = np.asarray(ys)[:, 30:, 0].mean(axis=1)
    # Within its sampling noise of the reference, state by state.
    np.testing.assert_allclose(means["mppi"], means["gradient"], rtol=0.01)


@pytest.mark.slow  # a fit and a closed loop: keeps the default suite under 10 min
def test_narx_rows_and_a_rollout_of_a_fitted_linear_model():
    jax.config.update("jax_enable_x64", True)
    y = np.arange(10.0)[:, None] ** 2
    u = -np.arange(10.0)[:, None]
    features, labels = narx_learning_set(y, u, 2, 3)
    # Row 0 is k = 2: y[1..2], u[0..2] -> y[3] - y[2].
    np.testing.assert_array_equal(features[0], [1, 4, 0, -1, -2])
    assert labels[0, 0] == 9 - 4 and features.shape == (7, 5)

    plant, rng = linear_plant(), np.random.default_rng(2)
    u_record = rng.uniform(0, 1, (3000, 1))
    _, y_record, _ = simulate(plant, jnp.zeros(2), jnp.asarray(u_record))
    narx = NarxSettings(2, 2, MLPTrainSettings(widths=(32, 32), max_epochs=100, n_members=2,
                                               spread_weight=0.0))
    params = fit_narx(np.asarray(y_record), u_record, narx)
    u_test = rng.uniform(0, 1, (40, 1))
    _, y_test, _ = simulate(plant, jnp.array([0.5, 0.3]), jnp.asarray(u_test))
    # From k = 20, ten samples ahead under the inputs that were applied.
    # y_hist = y[19..20], u_hist = u[19], u_future = u[20..29] -> y[21..30].
    predicted = narx_rollout(params, jnp.asarray(y_test[19:21]), jnp.asarray(u_test[19:20]),
                             jnp.asarray(u_test[20:30]))
    np.testing.assert_allclose(predicted[:, 0], y_test[21:31, 0], atol=0.02)

    profile = InputProfile(10, (0, 9))
    controller = make_learned_dynamics_controller(
        narx, profile, Search("mppi", n_starts=2, n_iterations=3, n_samples=8),
        economic_cost(), plant.u_lo, plant.u_hi, 1)
    run = batched_closed_loop(plant, controller, 25)
    x0s = jnp.array([[0.0, 0.0], [1.0, 0.5]])
    warm = jnp.full((2, 10, 1), 0.5)
    result = run(params, x0s, warm, jax.random.split(jax.random.PRNGKey(0), 2))
    assert np.asarray(result.u).shape == (2, 25, 1)
    assert np.all(np.asarray(result.n_evals)[:, 10:] == 2 * (1 + 3 * 8))  # counted
    # The economic cost rewards a high output, which a high input brings: the plan goes up.
    assert float(np.asarray(result.u)[:, 15:].mean()) > 0.8
    with pytest.raises(ValueError, match="lags"):
        make_learned_dynamics_controller(NarxSettings(20, 2), profile, Search("mppi"),
                                         economic_cost(), plant.u_lo, plant.u_hi, 1)


@pytest.mark.slow  # two peers on the pipeline's own scenarios: in the slow suite
def test_the_side_by_side_runs_each_peer_on_the_pipelines_scenarios():
    from benchmarks.peers.side_by_side import run_deepc, run_learned_dynamics
    from jaxmpc.config import config_from_dict
    from jaxmpc.pipeline import collect_data, prepare

    from test_experiment import TINY

    jax.config.update("jax_enable_x64", True)
    setup = prepare(config_from_dict(dict(TINY, closed_loop=dict(
        TINY["closed_loop"], windows=[[0.6, 1.2]]))))
    record = collect_data(setup, progress=False)
    deepc = run_deepc(setup, record, DeePCSettings(t_ini=5, n_columns=200, condensed=True),
                      "mean_y")
    assert len(deepc["per_state"]) == 2 and deepc["failed_decisions"] == 0
    narx = NarxSettings(2, 2, MLPTrainSettings(widths=(8,), max_epochs=3, n_members=2))
    params = fit_narx(record.y, record.u, narx)
    learned = run_learned_dynamics(setup, params, narx,
                                   Search("mppi", n_starts=2, n_iterations=2, n_samples=4),
                                   "mean_y")
    assert len(learned["per_state"]) == 2 and learned["evaluations_per_decision"] == 2 * 9
    for result in (deepc, learned):
        assert all(0 < v < 0.2 for v in result["per_state"])  # product concentrations


def test_the_side_by_side_counts_evaluations_as_the_searches_do():
    from benchmarks.peers.side_by_side import evaluations_per_decision, mppi_search

    ours = Search("gradient", n_starts=2, gradient_steps=40)
    assert evaluations_per_decision(ours, 20) == 2 * 41  # value + gradient, each step
    # Torczon: every iteration evaluates the n reflected (or expanded) vertices twice.
    counts = [evaluations_per_decision(Search("torczon", n_iterations=k), 3) for k in (4, 5)]
    assert counts[1] - counts[0] == 2 * 3
    # The learned-dynamics planner gets ours' budget (x1) and at most x4 of it.
    assert evaluations_per_decision(mppi_search(ours, 82, 1), 20) == 82
    x4 = mppi_search(ours, 82, 4)  # per start 1 + iterations x samples, never above 4 x 82
    assert 4 * 82 - 8 < x4.n_starts * (1 + x4.n_iterations * x4.n_samples) <= 4 * 82


def test_the_side_by_side_scores_a_run_as_the_study_does():
    from types import SimpleNamespace

    from benchmarks.peers.side_by_side import headline_scores

    rng = np.random.default_rng(0)
    y, u = rng.uniform(size=(3, 40, 1)), rng.uniform(size=(3, 40, 1))
    tau, window = 0.1, (1.0, 3.0)
    inside = slice(10, 30)
    setup = SimpleNamespace(
        plant=SimpleNamespace(tau=tau), cost=lambda y, u: -jnp.mean(u[:, 0] * y[:, 0]),
        config=SimpleNamespace(closed_loop=SimpleNamespace(windows=[(0.0, 1.0), window])))
    np.testing.assert_allclose(headline_scores(setup, y, u, "mean_y"),
                               y[:, inside, 0].mean(axis=1))
    np.testing.assert_allclose(headline_scores(setup, y, u, "value"),
                               (u[:, inside, 0] * y[:, inside, 0]).mean(axis=1), rtol=1e-6)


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


@pytest.mark.slow  # a study, the side by side and its timing run, end to end at tiny sizes
def test_the_side_by_side_and_its_timing_run_from_a_study_artifact(tmp_path):
    import json

    from benchmarks.peers import side_by_side, timing
    from jaxmpc.config import load_config
    from jaxmpc.study import study

    config_path = tmp_path / "tiny_peers.toml"
    config_path.write_text(TINY_STUDY)
    ours = tmp_path / "ours.json"
    study(load_config(config_path), tmp_path / "runs", artifact=ours, progress=False)
    out, timed = tmp_path / "side.json", tmp_path / "timing.json"
    common = ["--config", str(config_path), "--ours", str(ours), "--lambda-g", "10",
              "--lambda-y", "1e4", "--deepc-linearisations", "2", "--out", str(out)]
    assert side_by_side.main(common + ["--seeds", "3", "--methods", "deepc"]) == 0
    # A second run adds a method and keeps the first's runs and grid.
    assert side_by_side.main(common + ["--seeds", "3", "--methods", "learned_dynamics"]) == 0
    bench = json.loads(out.read_text())
    entry = bench["budgets"]["2500"]
    assert set(entry["methods"]) == {"deepc", "learned_dynamics x1"}
    assert entry["validation"]["deepc"]["chosen"] == "10,10000"
    assert len(bench["commands"]) == 2 and entry["our_evaluations_per_decision"] > 0
    assert bench["metric"] == json.loads(ours.read_text())["study"]["metric"] == "value"
    for runs in entry["methods"].values():
        assert runs["3"]["metric"] == "value" and len(runs["3"]["per_state"]) == 2
        assert all(0 < v < 5 for v in runs["3"]["per_state"])  # productivities D X
    assert timing.main(["--config", str(config_path), "--seed", "3", "--states", "2",
                        "--rounds", "2", "--side-by-side", str(out), "--deepc-linearisations",
                        "2", "--out", str(timed)]) == 0
    rows = json.loads(timed.read_text())["methods"]
    assert set(rows) == {"ours", "deepc", "learned_dynamics x1"}
    assert all(len(r["ms_per_decision"]) == 2 and r["median_ms"] > 0 for r in rows.values())


def test_the_narx_cost_of_each_window_is_its_rollout_scored_looped_or_vmapped():
    from benchmarks.peers.prediction import narx_costs
    from benchmarks.peers.side_by_side import NARX

    rng = np.random.default_rng(3)
    y, u = rng.uniform(size=(120, 1)), rng.uniform(size=(120, 1))
    params = fit_narx(y, u, NarxSettings(NARX.y_lags, NARX.u_lags, MLPTrainSettings(
        widths=(4,), max_epochs=2, n_members=2, batch_size=16)))
    cost, horizon, ks = economic_cost(0.3), 10, np.array([5, 40, 100])
    vmapped = narx_costs(params, cost, y, u, ks, horizon)
    p, q = NARX.y_lags, NARX.u_lags
    looped = [float(cost(narx_rollout(params, y[k - p + 1:k + 1], u[k - q + 1:k],
                                      u[k:k + horizon]), u[k:k + horizon])) for k in ks]
    np.testing.assert_allclose(vmapped, looped, rtol=1e-5)


def test_prediction_errors_are_not_dominated_by_a_runaway_rollout():
    from benchmarks.peers.prediction import prediction_errors

    truth = np.linspace(-1.0, 1.0, 100)
    predicted = truth + 0.01
    predicted[:3] = [1e9, np.inf, np.nan]  # three windows whose rollout ran away
    errors = prediction_errors(truth, predicted)
    assert errors["median_abs_error"] == pytest.approx(0.01)
    assert errors["share_beyond_std"] == pytest.approx(0.03)
    assert errors["n_nonfinite"] == 2 and errors["mae"] > 1e6  # the mean is dominated
