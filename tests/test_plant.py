import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from jaxmpc.excitation import random_piecewise_constant
from jaxmpc.plant import (
    PLANT_OK,
    PLANT_SOLVE_FAILED,
    check_rk4_stability,
    simulate,
    step_plant,
    vector_field_plant,
)
from jaxmpc.plants import CSTR_INITIAL_STATES, bailey_cstr, cstr_vector_field
from jaxmpc.plants.chemostat import (
    CHEMOSTAT_FEED,
    CHEMOSTAT_KS,
    CHEMOSTAT_MU_MAX,
    CHEMOSTAT_YIELD,
    chemostat,
    chemostat_vector_field,
)
from helpers import flat_settings


def reference_solve(x0, u, tau, vector_field=cstr_vector_field):
    """High-accuracy scipy Radau solve, sample by sample (zero-order hold)."""
    field = jax.jit(vector_field)  # one compiled call per evaluation, not one per op
    xs = [np.asarray(x0, float)]
    for u_k in u:
        sol = solve_ivp(lambda t, x: np.asarray(field(x, u_k)), (0, tau), xs[-1],
                        method="Radau", rtol=1e-11, atol=1e-13)
        xs.append(sol.y[:, -1])
    return np.stack(xs)


def numpy_cstr(x, u):
    """The CSTR's vector field in plain NumPy (as written in docs/cstr.md), for
    scipy: independent of the library's JAX code, and fast."""
    r1 = 1e4 * x[0] ** 2 * np.exp(-1.0 / x[2])
    r2 = 400.0 * x[0] * np.exp(-0.55 / x[2])
    return np.array([1.0 - r1 - r2 - x[0], r1 - x[1], u - x[2]])


def numpy_cstr_jacobian(x):
    """The Jacobian of [`numpy_cstr`] in ``x`` (it does not depend on ``u``), so that Radau
    does not estimate it by finite differences."""
    e1, e2 = np.exp(-1.0 / x[2]), np.exp(-0.55 / x[2])
    r1, r2 = 1e4 * x[0] ** 2 * e1, 400.0 * x[0] * e2
    dr1 = np.array([2e4 * x[0] * e1, 0.0, r1 / x[2] ** 2])
    dr2 = np.array([400.0 * e2, 0.0, 0.55 * r2 / x[2] ** 2])
    return np.array([-dr1 - dr2 - np.array([1.0, 0.0, 0.0]),
                     dr1 - np.array([0.0, 1.0, 0.0]),
                     [0.0, 0.0, -1.0]])


def radau_segments(x0, u, tau):
    """scipy Radau (rtol 1e-9) over each constant segment of ``u: (T, 1)``, sampled every
    ``tau``: states ``(T + 1, 3)``. 1e-9 is four orders below the tolerance the plant is held
    to (1e-5); it agrees with a solve at rtol 1e-11 to 1.4e-9 on the nine reference states, in
    a third of the time (6.5 s against 22 s on one core, 2026-12-24)."""
    u = np.asarray(u)[:, 0]
    starts = np.flatnonzero(np.r_[True, u[1:] != u[:-1]])
    xs = [np.asarray(x0, float)]
    for a, b in zip(starts, np.r_[starts[1:], len(u)]):
        t_eval = tau * np.arange(1, b - a + 1)
        sol = solve_ivp(lambda t, x, v=u[a]: numpy_cstr(x, v), (0.0, t_eval[-1]), xs[-1],
                        method="Radau", rtol=1e-9, atol=1e-12, t_eval=t_eval,
                        jac=lambda t, x: numpy_cstr_jacobian(x))
        xs.extend(sol.y.T)
    return np.stack(xs)


@pytest.fixture(scope="module")
def radau_reference():  # its tests share one pytest-xdist worker: one solve for all of them
    u = np.asarray(random_piecewise_constant(jax.random.PRNGKey(3), 300, [0.049], [0.449],
                                             1, 20))
    return u, np.stack([radau_segments(x0, u, 0.02) for x0 in CSTR_INITIAL_STATES])


def simulate_states(plant, u):
    run = jax.jit(jax.vmap(lambda x0: simulate(plant, x0, jnp.asarray(u))[0]))
    return np.asarray(run(jnp.asarray(CSTR_INITIAL_STATES)))


@pytest.mark.xdist_group("radau_reference")
@pytest.mark.parametrize("integrator", ["kvaerno5", "tsit5"])
def test_plant_matches_radau_on_all_nine_reference_states(integrator, radau_reference):
    # 300 samples from each of the 9 reference states at rtol 1e-5 (measured: 1e-7 to 3e-7
    # for Kvaerno5, up to 3e-6 for Tsit5).
    u, reference = radau_reference
    np.testing.assert_allclose(simulate_states(bailey_cstr(integrator), u), reference,
                               rtol=1e-5, atol=1e-9)


@pytest.mark.xdist_group("radau_reference")
def test_the_papers_rk4_step_fails_that_tolerance_from_every_reference_state(radau_reference):
    # So the test above can tell an accurate plant from the paper's discretisation (whose
    # error is ~1e-3 from the mild states and unbounded from the hot ones).
    u, reference = radau_reference
    rk4 = simulate_states(bailey_cstr("rk4"), u)
    error = np.abs(rk4 - reference) / (np.abs(reference) + 1e-9)
    assert np.all(error.reshape(9, -1).max(axis=1) > 1e-4)


def test_rk4_option_is_the_papers_discretisation_and_unstable_when_hot():
    rk4 = bailey_cstr(integrator="rk4")
    # From the hot, reactant-rich state one RK4 step of 0.02 overshoots x2 wildly (~15).
    x1, _ = rk4.step(jnp.array([0.5, 0.0, 0.3]), jnp.array([0.2]))
    assert float(x1[1]) > 5.0 and float(x1[0]) == 0.0
    # From a mild state it agrees with the accurate solve.
    accurate = bailey_cstr()
    x0 = jnp.array([0.1, 0.1, 0.15])
    np.testing.assert_allclose(rk4.step(x0, jnp.array([0.15]))[0],
                               accurate.step(x0, jnp.array([0.15]))[0], rtol=1e-4)


def test_step_plant_and_failure_is_data():
    plant = step_plant(lambda x, u: 0.5 * x + u, lambda x: x, 0.0, 1.0, 1.0, n_x=1, n_y=1)
    xs, ys, status = simulate(plant, jnp.array([1.0]), jnp.ones((3, 1)))
    np.testing.assert_allclose(np.asarray(xs)[:, 0], [1.0, 1.5, 1.75, 1.875])
    assert int(status) == PLANT_OK
    bad = step_plant(lambda x, u: x / 0.0 * 0.0, lambda x: x, 0.0, 1.0, 1.0, n_x=1, n_y=1)
    assert int(simulate(bad, jnp.array([1.0]), jnp.ones((2, 1)))[2]) == PLANT_SOLVE_FAILED


@pytest.mark.parametrize("lo, hi", [(0.5, 0.1), (0.2, 0.2), ([], []), (0.0, np.inf)])
def test_bad_input_box_is_a_clear_error(lo, hi):
    with pytest.raises(ValueError, match="input box"):
        vector_field_plant(cstr_vector_field, lambda x: x[1:2], lo, hi, 0.02, 3, 1)


def test_bad_initial_state_and_integrator():
    plant = bailey_cstr()
    with pytest.raises(ValueError, match="x0 must have shape"):
        plant.check_state([0.1, 0.2])
    with pytest.raises(ValueError, match="finite"):
        plant.check_state([0.1, np.nan, 0.2])
    assert plant.check_state(CSTR_INITIAL_STATES).shape == (9, 3)
    with pytest.raises(ValueError, match="integrator"):
        bailey_cstr(integrator="euler")


def test_rk4_warns_outside_its_stable_region():
    rk4 = bailey_cstr(integrator="rk4")
    with pytest.warns(UserWarning, match=r"unstable from initial state\(s\) \[\[0.5, 0.0, 0.3\]\]"):
        bad = check_rk4_stability(rk4, [(0.05, 0.05, 0.10), (0.5, 0.0, 0.3)])
    assert bad == [1]
    assert check_rk4_stability(bailey_cstr(), [(0.5, 0.0, 0.3)]) == []
    # The step it checks against (scipy's Radau, NumPy in and out) is the adaptive solve's.
    adaptive = bailey_cstr(integrator="tsit5")
    for x0, u in [((0.5, 0.0, 0.3), rk4.u_hi), ((0.05, 0.05, 0.10), rk4.u_lo)]:
        accurate, status = rk4.accurate_step(np.array(x0), u)
        assert status == PLANT_OK
        np.testing.assert_allclose(accurate, adaptive.step(jnp.array(x0), jnp.array(u))[0],
                                   rtol=1e-4, atol=1e-7)


def test_user_plant_errors_are_caught_before_tracing():
    # Wrong shapes are caught when the plant is built (traced on abstract values).
    with pytest.raises(ValueError, match=r"plant step must return an array of shape \(1,\)"):
        step_plant(lambda x, u: jnp.concatenate([x, u]), lambda x: x, 0.0, 1.0, 1.0,
                   n_x=1, n_y=1)
    with pytest.raises(ValueError, match=r"plant vector_field must return an array of shape"):
        vector_field_plant(lambda x, u: x[:1], lambda x: x, 0.0, 1.0, 0.1, n_x=2, n_y=2)
    blows_up = step_plant(lambda x, u: x / 0.0, lambda x: x, 0.0, 1.0, 1.0, n_x=1, n_y=1)
    with pytest.raises(ValueError, match="non-finite values"):
        blows_up.check([0.5])
    with pytest.raises(ValueError, match=r"plant output must return an array of shape \(1,\)"):
        step_plant(lambda x, u: x, lambda x: jnp.concatenate([x, x]), 0.0, 1.0, 1.0,
                   n_x=1, n_y=1)
    bailey_cstr().check([0.1, 0.1, 0.15])  # a good plant passes


def test_a_two_input_two_output_plant_runs_through_the_same_api():
    import jax

    from jaxmpc.closed_loop import batched_closed_loop
    from jaxmpc.controller import make_controller
    from jaxmpc.costs import check_cost
    from jaxmpc.learning_set import build_learning_set
    from jaxmpc.surrogates import fit_forest, forest_predict, forest_to_jax

    # Two tanks fed by two pumps; profit = outflow value minus pumping cost.
    def step(x, u):
        return x + 0.1 * (u - 0.5 * jnp.sqrt(jnp.maximum(x, 0.0)) + jnp.array([0.0, 0.2]) * x[::-1])

    plant = step_plant(step, lambda x: 0.5 * jnp.sqrt(jnp.maximum(x, 0.0)), [0.0, 0.0],
                       [1.0, 0.5], 0.1, n_x=2, n_y=2)
    plant.check([0.5, 0.5])

    def profit_cost(y_future, u_future):
        return -(jnp.mean(y_future @ jnp.array([1.0, 2.0])) - jnp.mean(u_future ** 2))

    check_cost(profit_cost, 10, 2, 2)
    u = random_piecewise_constant(jax.random.PRNGKey(0), 1500, plant.u_lo, plant.u_hi, 1, 15)
    _, y, _ = simulate(plant, jnp.array([0.5, 0.5]), u)
    ls = build_learning_set(y, u, 10, profit_cost)
    assert ls.features.shape[1] == 3 * (2 + 2 * 2)
    params = forest_to_jax(fit_forest(ls.features, ls.labels, n_estimators=3,
                                      max_leaf_nodes=50))
    controller = make_controller(flat_settings(horizon=10, knots=(0, 3), n_iterations=5),
                                 forest_predict, plant.u_lo, plant.u_hi, n_y=2)
    run = batched_closed_loop(plant, controller, 40, cost=profit_cost)
    result = run(params, jnp.array([[0.2, 0.2], [0.8, 0.4]]), jnp.full((2, 10, 2), 0.3),
                 jax.random.split(jax.random.PRNGKey(1), 2))
    assert result.u.shape == (2, 40, 2) and result.y.shape == (2, 40, 2)
    assert np.all(np.asarray(result.u[:, 10:, 1]) <= 0.5 + 1e-12)  # per-channel box
    assert np.all(np.isfinite(np.asarray(result.realised_cost[:, 10:29])))


@pytest.mark.parametrize("feed_input", [False, True])
def test_chemostat_matches_radau_reference_and_its_steady_state(feed_input):
    plant = chemostat(feed_input=feed_input)
    x0 = np.array([0.5, 9.0])
    u = np.asarray(random_piecewise_constant(jax.random.PRNGKey(4), 80, plant.u_lo, plant.u_hi,
                                             1, 20))
    xs, ys, status = jax.jit(lambda x, u: simulate(plant, x, u))(jnp.asarray(x0), u)
    ref = reference_solve(x0, u, plant.tau, chemostat_vector_field)
    assert int(status) == PLANT_OK and ys.shape == (80, plant.n_y)
    np.testing.assert_allclose(np.asarray(xs), ref, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(np.asarray(ys), ref[:-1, : plant.n_y], rtol=1e-5, atol=1e-8)
    # Held at D = 0.6 the culture settles where mu(S) = D and X = Y (S_f - S).
    d = 0.6
    u_const = np.tile([d, CHEMOSTAT_FEED][: plant.n_u], (1500, 1))
    xs, _, _ = jax.jit(lambda x, u: simulate(plant, x, u))(jnp.asarray(x0), u_const)
    s_star = CHEMOSTAT_KS * d / (CHEMOSTAT_MU_MAX - d)
    np.testing.assert_allclose(np.asarray(xs[-1]),
                               [CHEMOSTAT_YIELD * (CHEMOSTAT_FEED - s_star), s_star], rtol=1e-6)


@pytest.mark.parametrize("integrator, n_steps, tol", [("rk4", 8, 5e-4), ("tsit5", 8, 3e-4)])
def test_fixed_step_plant_stays_close_to_the_adaptive_solve(integrator, n_steps, tol):
    # A pulse train at the top of the box from the hot, reactant-rich states: where the single
    # RK4 step of tau blows up, 8 equal steps per sample stay within tol of the adaptive solve.
    # The default adaptive solve is within 1e-6 of Radau (test above): a fine reference here.
    fixed, accurate = bailey_cstr(integrator, fixed_steps=n_steps), bailey_cstr()
    u = np.full((300, 1), 0.049)
    u[:15], u[100:115], u[200:215] = 0.449, 0.449, 0.449
    x0s = jnp.asarray([(0.5, 0.0, 0.3), (0.08, 0.08, 0.4), (0.05, 0.05, 0.10)])
    run = lambda p: jax.vmap(lambda x0: simulate(p, x0, jnp.asarray(u))[0])(x0s)  # noqa: E731
    np.testing.assert_allclose(np.asarray(run(fixed)), np.asarray(run(accurate)), atol=tol)


def test_fixed_steps_needs_an_explicit_integrator():
    with pytest.raises(ValueError, match="fixed_steps"):
        bailey_cstr("kvaerno5", fixed_steps=8)
    with pytest.raises(ValueError, match="fixed_steps"):
        bailey_cstr("rk4", fixed_steps=0)
