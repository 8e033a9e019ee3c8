"""Learn from a recorded CSV alone and drive the plant step by step outside the library."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.closed_loop import batched_closed_loop
from jaxmpc.controller import make_controller
from jaxmpc.costs import economic_cost
from jaxmpc.excitation import random_piecewise_constant
from jaxmpc.learning_set import build_learning_set
from jaxmpc.live import LiveController, load_recording
from jaxmpc.plant import simulate
from jaxmpc.plants import bailey_cstr
from jaxmpc.surrogates import fit_forest, forest_predict, forest_to_jax
from helpers import drive_step_by_step, flat_settings, forest_problem

HORIZON = 20


def write_csv(path, t, y, u):
    rows = ["time,product,heat"] + [f"{float(a)!r},{float(b)!r},{float(c)!r}"
                                    for a, b, c in zip(t, y, u)]
    path.write_text("\n".join(rows) + "\n")


def test_controller_from_csv_drives_the_plant_like_the_library_loop(tmp_path):
    plant = bailey_cstr(integrator="tsit5")
    u = random_piecewise_constant(jax.random.PRNGKey(0), 3000, plant.u_lo, plant.u_hi, 1, 20)
    _, y, _ = jax.jit(lambda x, u: simulate(plant, x, u))(jnp.array([0.1, 0.1, 0.15]), u)
    csv = tmp_path / "record.csv"
    write_csv(csv, np.arange(3000) * plant.tau, np.asarray(y)[:, 0], np.asarray(u)[:, 0])

    # From here on only the file: no plant in the learning.
    y_rec, u_rec = load_recording(csv, ["product"], ["heat"])
    np.testing.assert_array_equal(y_rec, np.asarray(y))
    ls = build_learning_set(y_rec, u_rec, HORIZON, economic_cost(0.0))
    params = forest_to_jax(fit_forest(ls.features, ls.labels, n_estimators=5,
                                      max_leaf_nodes=200))
    controller = make_controller(flat_settings(horizon=HORIZON, knots=(0, 4),
                                                    n_iterations=8),
                                 forest_predict, 0.049, 0.449, n_y=1)

    n_steps, x0 = 100, jnp.array([0.3, 0.05, 0.05])
    key = jax.random.PRNGKey(7)
    warmup = random_piecewise_constant(jax.random.PRNGKey(3), HORIZON, plant.u_lo, plant.u_hi,
                                       1, 20)
    inside = batched_closed_loop(plant, controller, n_steps)(params, x0[None], warmup[None],
                                                              key[None])

    # The same plant simulated by the user, sample by sample, with the live controller.
    live = LiveController(controller, params, key)
    us, ys, _ = drive_step_by_step(plant, live, x0, warmup, key, n_steps)
    np.testing.assert_allclose(us, inside.u[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ys, inside.y[0], rtol=1e-9, atol=1e-12)
    assert live.last["n_evals"] == 3 + 8 * 4 and not live.last["guarded"]
    with pytest.raises(ValueError, match=r"y_past must have shape \(20, 1\)"):
        live(np.zeros((5, 1)), np.zeros((HORIZON, 1)))


def test_recordings_with_bad_columns_or_cells_are_clear_errors(tmp_path):
    csv = tmp_path / "r.csv"
    csv.write_text("time,y,u\n0,0.1,0.2\n1,0.2,abc\n")
    with pytest.raises(ValueError, match=r"row 3, column 'u': not a number: 'abc'"):
        load_recording(csv, ["y"], ["u"])
    with pytest.raises(ValueError, match=r"missing column\(s\) \['temp'\]"):
        load_recording(csv, ["y"], ["temp"])
    with pytest.raises(ValueError, match="not found"):
        load_recording(tmp_path / "none.csv", ["y"], ["u"])
    npz = tmp_path / "r.npz"
    np.savez(npz, y=np.array([0.1, np.nan]), u=np.array([0.2, 0.3]))
    with pytest.raises(ValueError, match="NaN or inf"):
        load_recording(npz, ["y"], ["u"])
    np.savez(npz, y=np.array([0.1, 0.2]), u=np.array([0.2, 0.3]))
    y, u = load_recording(npz, ["y"], ["u"])
    assert y.shape == (2, 1) and u.shape == (2, 1)


@pytest.mark.slow  # end to end (a second process): in the slow suite, to keep the default one under 10 min
def test_isolated_controller_decides_exactly_as_in_process(monkeypatch):
    p = forest_problem(horizon=HORIZON, n_samples=2000, max_leaf_nodes=100, n_starts=2,
                       n_iterations=8)
    controller, params, y, u = p.controller, p.params, p.y, p.u
    key = jax.random.PRNGKey(5)
    here = LiveController(controller, params, key)
    with LiveController(controller, params, key, isolate=True) as away:
        for k in range(6):  # the worker keeps its own warm start and key stream
            y_past, u_past = np.asarray(y[k:k + HORIZON]), np.asarray(u[k:k + HORIZON])
            np.testing.assert_array_equal(away(y_past, u_past), here(y_past, u_past))
            assert away.last == here.last
        override = jax.random.PRNGKey(11)  # a call's own key, sent as raw bytes
        np.testing.assert_array_equal(away(y_past, u_past, key=override),
                                      here(y_past, u_past, key=override))
        assert away.last == here.last
        with pytest.raises(ValueError, match="u_past must have shape"):
            away(y_past, u_past[:3])
    # Without busy-polling (every message waits in a blocking read) the decisions are the same.
    here = LiveController(controller, params, key)
    with LiveController(controller, params, key, isolate=True, spin_s=0) as away:
        for k in range(3):
            y_past, u_past = np.asarray(y[k:k + HORIZON]), np.asarray(u[k:k + HORIZON])
            np.testing.assert_array_equal(away(y_past, u_past), here(y_past, u_past))
    # A caller that may use one core only shares it with the worker: neither side polls.
    import os

    only = max(os.sched_getaffinity(0))
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {only})
    here = LiveController(controller, params, key)
    with LiveController(controller, params, key, isolate=True) as away:
        assert away.spin_s == 0.0
        y_past, u_past = np.asarray(y[:HORIZON]), np.asarray(u[:HORIZON])
        np.testing.assert_array_equal(away(y_past, u_past, key=key),
                                      here(y_past, u_past, key=key))
    monkeypatch.undo()
    with pytest.raises(ValueError, match="core must be one of"):
        LiveController(controller, params, key, isolate=True, core=10_000)
    for bad in (-1.0, float("nan"), "2ms", True):
        with pytest.raises(ValueError, match="spin_s must be"):
            LiveController(controller, params, key, isolate=True, spin_s=bad)


def test_aligned_blocks_carry_their_phase_through_the_library_loop_and_the_live_one():
    # An aligned block profile makes the decision depend on k mod 5: the batched loop carries
    # the phase in its plan state, the live controller in its own; both must decide alike.
    # A smooth made-up surrogate (a quadratic in the regressor) so that the gradient search
    # moves and the profile's phase shows in every decision.
    import dataclasses

    plant = bailey_cstr(integrator="tsit5")
    settings = flat_settings(horizon=HORIZON, knots=(0, 5, 10, 15), profile="constant",
                             solver="gradient", gradient_steps=10)
    aligned = dataclasses.replace(settings, profile=dataclasses.replace(settings.profile,
                                                                        aligned=True))
    width = settings.features.width(1, 1)
    params = {"w": jnp.asarray(np.random.default_rng(0).normal(size=width))}

    def predict(params, f):
        return jnp.sum(params["w"] * f) + 10.0 * jnp.sum(f ** 2)

    n_steps, x0, key = HORIZON + 23, jnp.array([0.3, 0.05, 0.05]), jax.random.PRNGKey(7)
    warmup = random_piecewise_constant(jax.random.PRNGKey(3), HORIZON, plant.u_lo, plant.u_hi,
                                       1, 20)
    runs = {}
    for name, s in (("fixed", settings), ("aligned", aligned)):
        controller = make_controller(s, predict, plant.u_lo, plant.u_hi, n_y=1)
        runs[name] = batched_closed_loop(plant, controller, n_steps)(
            params, x0[None], warmup[None], key[None])
    controller = make_controller(aligned, predict, plant.u_lo, plant.u_hi, n_y=1)
    live = LiveController(controller, params, key)
    us, ys, _ = drive_step_by_step(plant, live, x0, warmup, key, n_steps)
    np.testing.assert_allclose(us, runs["aligned"].u[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ys, runs["aligned"].y[0], rtol=1e-9, atol=1e-12)
    assert int(live.phase) == (n_steps - HORIZON) % 5
    # The phase changes the decisions: the same surrogate on the fixed grid decides otherwise.
    assert not np.allclose(runs["aligned"].u[0, HORIZON:], runs["fixed"].u[0, HORIZON:])
