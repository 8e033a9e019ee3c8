import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.controller import make_controller
from jaxmpc.optimisers import Search
from jaxmpc.optimisers.gradient import multistart_gradient, projected_gradient, refine
from jaxmpc.optimisers.torczon import multistart_torczon
from jaxmpc.surrogates.mlp import (MLPTrainSettings, check_mlp_params, fit_mlp, mlp_predict,
                                   refit_mlp)
from helpers import flat_settings

SETTINGS = MLPTrainSettings(widths=(32, 32), max_epochs=40, patience=10, batch_size=128,
                            n_members=3)


@pytest.fixture(scope="module")
def fitted():
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, size=(3000, 9))
    y = 0.08 + 0.01 * (np.sin(2 * x[:, 6]) * x[:, 7] + x[:, 8] ** 2 - 0.3 * x[:, 0])
    return x, y, fit_mlp(x[:2000], y[:2000], SETTINGS, progress=False)


def test_mlp_fits_a_smooth_function(fitted):
    x, y, fit = fitted
    pred = np.asarray(jax.vmap(lambda f: mlp_predict(fit.params, f))(jnp.asarray(x[2000:])))
    r2 = 1 - np.sum((pred - y[2000:]) ** 2) / np.sum((y[2000:] - y[2000:].mean()) ** 2)
    assert r2 > 0.95
    assert len(fit.history) >= fit.best_epoch + 1 and fit.train_s > 0


def test_training_is_reproducible(fitted):
    x, y, fit = fitted
    again = fit_mlp(x[:2000], y[:2000], SETTINGS, progress=False)
    for a, b in zip(jax.tree_util.tree_leaves(fit.params), jax.tree_util.tree_leaves(again.params)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("spread_weight", [0.0, 1.0])
def test_gradient_through_features_and_mlp_matches_finite_differences(fitted, rng,
                                                                      spread_weight):
    _, _, fit = fitted
    # In float64 so that central differences are accurate.
    params = fit.params.replace(
        weights=jax.tree_util.tree_map(lambda a: a.astype(jnp.float64), fit.params.weights),
        spread_weight=jnp.asarray(spread_weight))
    settings = flat_settings(horizon=50, knots=(0, 5, 10, 20), n_moments=3)
    ctrl = make_controller(settings, mlp_predict, 0.049, 0.449, n_y=1)
    past = jnp.asarray(rng.uniform(-1, 1, size=6))
    x = jnp.asarray(rng.uniform(0.1, 0.4, size=4))
    args = (params, past, 0)
    grad = np.asarray(jax.grad(ctrl.objective)(x, args))
    eps = 1e-6
    fd = [(ctrl.objective(x.at[i].add(eps), args) - ctrl.objective(x.at[i].add(-eps), args))
          / (2 * eps) for i in range(4)]
    np.testing.assert_allclose(grad, np.asarray(fd), rtol=1e-5, atol=1e-9)


def test_projected_gradient_finds_box_constrained_minimum():
    def fn(x, c):
        return jnp.sum((x - c) ** 2)

    lo, hi = jnp.zeros(3), jnp.ones(3)
    result = projected_gradient(fn, jnp.array([0.5, 0.5, 0.5]), jnp.array([0.2, 1.5, -0.3]),
                                lo, hi, 400, 0.02)
    np.testing.assert_allclose(result.x, [0.2, 1.0, 0.0], atol=1e-3)
    assert int(result.n_evals) == 401


def test_refinement_is_never_worse_on_random_problems(fitted, rng):
    _, _, fit = fitted
    settings = flat_settings(horizon=50, knots=(0, 10), n_moments=3)
    ctrl = make_controller(settings, mlp_predict, 0.049, 0.449, n_y=1)
    lo, hi = jnp.full(2, 0.049), jnp.full(2, 0.449)

    @jax.jit
    def both(past, warm, key):
        args = (fit.params, past, 0)
        base = multistart_torczon(ctrl.objective, key, warm, args, lo, hi, 3, 10, 0.1)
        return base, refine(ctrl.objective, base, args, lo, hi, 20, 0.05)

    improved = 0
    for i in range(25):
        past = jnp.asarray(rng.uniform(-1, 1, size=6))
        warm = jnp.asarray(rng.uniform(0.049, 0.449, size=2))
        base, refined = both(past, warm, jax.random.PRNGKey(i))
        assert float(refined.f) <= float(base.f)
        assert float(refined.f) == pytest.approx(
            float(ctrl.objective(refined.x, (fit.params, past, 0))), rel=1e-6)  # float32 net
        assert np.all(np.asarray(refined.x) >= 0.049) and np.all(np.asarray(refined.x) <= 0.449)
        improved += float(refined.f) < float(base.f)
    assert improved > 0  # refinement does something on a smooth cost


def test_multistart_gradient_vmapped_equals_looped(key):
    def fn(x, args):
        return jnp.sin(5 * x[0]) + (x[1] - 0.3) ** 2

    lo, hi = jnp.zeros(2), jnp.ones(2)
    warm = jnp.array([0.9, 0.9])
    multi = multistart_gradient(fn, key, warm, None, lo, hi, 4, 30)
    starts = jnp.concatenate([warm[None], jax.random.uniform(key, (3, 2), warm.dtype, lo, hi)])
    looped = [projected_gradient(fn, s, None, lo, hi, 30) for s in starts]
    best = int(np.argmin([float(r.f) for r in looped]))
    np.testing.assert_allclose(multi.x, looped[best].x, rtol=1e-12)


@pytest.mark.users_compilation  # vmapped equals looped to the last bit
@pytest.mark.parametrize("solver", ["gradient", "torczon", "torczon+gradient"])
def test_switch_margin_keeps_the_warm_plan_unless_another_start_is_clearly_lower(solver):
    # Two basins with known minima: x = 0.2 (value 0) and x = 0.8 (value -0.05). The warm
    # start lies in the first, the fixed start in the second.
    def fn(x, args):
        return jnp.minimum(jnp.sum((x - 0.2) ** 2), jnp.sum((x - 0.8) ** 2) - args)

    lo, hi = jnp.zeros(1), jnp.ones(1)
    warm, other = jnp.array([0.25]), jnp.array([[0.75]])
    key = jax.random.PRNGKey(0)
    plain = Search(solver=solver, n_starts=2, n_iterations=40, gradient_steps=200,
                   gradient_learning_rate=0.05)
    looped = [dataclasses.replace(plain, n_starts=1)(fn, key, start, 0.05, lo, hi)
              for start in (warm, other[0])]
    np.testing.assert_allclose([float(r.x[0]) for r in looped], [0.2, 0.8], atol=1e-3)
    for margin, winner in ((0.0, 1), (0.04, 1), (0.06, 0)):
        search = dataclasses.replace(plain, switch_margin=margin)
        result = search(fn, key, warm, 0.05, lo, hi, fixed_starts=other)
        np.testing.assert_allclose(result.x, looped[winner].x, rtol=1e-12)
        assert float(result.f) == float(looped[winner].f)  # the value, not the handicapped one
        if solver != "torczon+gradient":  # that one refines the winner only
            assert int(result.n_evals) == sum(int(r.n_evals) for r in looped)


def test_bad_inputs_are_clear_errors(fitted):
    x, y, fit = fitted
    with pytest.raises(ValueError, match="labels contains NaN"):
        fit_mlp(x[:500], np.where(np.arange(500) == 7, np.nan, y[:500]), SETTINGS, progress=False)
    with pytest.raises(ValueError, match="standardisation is not finite"):
        fit_mlp(x[:1000], y[:1000] * 1e300, SETTINGS, progress=False)
    with pytest.raises(ValueError, match="training loss is not finite"):
        fit_mlp(x[:1000], y[:1000], MLPTrainSettings(widths=(8,), max_epochs=5, batch_size=64,
                                                     learning_rate=1e150), progress=False)
    with pytest.raises(ValueError, match="expects 9 features"):
        check_mlp_params(fit.params, 12)
    with pytest.raises(ValueError, match="standardisation"):
        check_mlp_params(fit.params.replace(x_std=fit.params.x_std[:5]), 9)
    with pytest.raises(ValueError, match="positive scales"):
        check_mlp_params(fit.params.replace(y_std=jnp.asarray(0.0)), 9)
    with pytest.raises(ValueError, match="activation"):
        MLPTrainSettings(activation="relu6")
    with pytest.raises(ValueError, match="solver"):
        flat_settings(solver="newton")
    with pytest.raises(ValueError, match="n_members"):
        MLPTrainSettings(n_members=0)


def test_ensemble_prediction_is_mean_plus_weighted_spread(fitted):
    x, _, fit = fitted
    row = jnp.asarray(x[0])
    members = []
    for m in range(fit.params.n_members):
        one = fit.params.replace(
            weights=jax.tree_util.tree_map(lambda a: a[m : m + 1], fit.params.weights))
        members.append(float(mlp_predict(one, row)))
    members = np.asarray(members)
    assert float(mlp_predict(fit.params, row)) == pytest.approx(members.mean(), rel=1e-6)
    weighted = fit.params.replace(spread_weight=jnp.asarray(2.0))
    assert float(mlp_predict(weighted, row)) == pytest.approx(
        members.mean() + 2.0 * members.std(), rel=1e-5)


def test_a_refit_continues_from_the_fitted_weights(fitted):
    x, y, fit = fitted
    continued = refit_mlp(fit.params, x[:2500], y[:2500], SETTINGS, progress=False)
    # The continued fit keeps the standardisation its weights were trained in, and runs on
    # the refit's budget with its learning rate.
    for field in ("x_mean", "x_std", "y_mean", "y_std"):
        np.testing.assert_array_equal(getattr(continued.params, field), getattr(fit.params, field))
    assert len(continued.history) <= SETTINGS.refit_epochs
    budget = dataclasses.replace(SETTINGS, learning_rate=SETTINGS.refit_learning_rate,
                                 max_epochs=SETTINGS.refit_epochs)
    same = fit_mlp(x[:2500], y[:2500], budget, progress=False, init=fit.params)
    for a, b in zip(jax.tree_util.tree_leaves(continued.params),
                    jax.tree_util.tree_leaves(same.params)):
        np.testing.assert_array_equal(a, b)
    # It starts where the fit is (its first validation loss is the fit's level, far below a
    # fresh start's) and it stays as good on rows it never saw.
    fresh = fit_mlp(x[:2500], y[:2500], SETTINGS, progress=False)
    assert continued.history[0] < 0.5 * fresh.history[0]
    pred = np.asarray(jax.vmap(lambda f: mlp_predict(continued.params, f))(jnp.asarray(x[2500:])))
    r2 = 1 - np.sum((pred - y[2500:]) ** 2) / np.sum((y[2500:] - y[2500:].mean()) ** 2)
    assert r2 > 0.95


def test_one_compiled_epoch_program_serves_a_fit_and_refits_on_growing_rows(fitted):
    # A data seed's first fit and its rounds' refits, on learning sets that grow each round
    # (1,300 -> 2,200 rows, 1,105 -> 1,870 of them training): one compiled epoch program,
    # counted by the program's compiled-program counter.
    from jaxmpc.surrogates.mlp import _member_epoch

    x, y, _ = fitted
    budget = dataclasses.replace(SETTINGS, max_epochs=2, refit_epochs=2)
    _member_epoch.clear_cache()
    fit = fit_mlp(x[:1300], y[:1300], budget, progress=False)
    for n_rows in (1600, 1900, 2200):
        fit = refit_mlp(fit.params, x[:n_rows], y[:n_rows], budget, progress=False)
    # A fit on every row without validation rows (a deployed fit) runs the same program.
    fit_mlp(x[:2500], y[:2500], dataclasses.replace(budget, validation="none"), progress=False)
    assert _member_epoch._cache_size() == 1


@pytest.mark.parametrize("bootstrap", [False, True])
def test_padding_the_rows_does_not_change_a_fit(fitted, monkeypatch, bootstrap):
    # Padded rows are not rows: padded four times further, every batch and so every weight
    # is the same, and the validation losses agree to rounding.
    import jaxmpc.surrogates.mlp as mlp

    x, y, _ = fitted
    budget = dataclasses.replace(SETTINGS, max_epochs=4, bootstrap=bootstrap)
    near = fit_mlp(x[:1500], y[:1500], budget, progress=False)
    # 1,275 training and 225 validation rows: padded to 4,096 and 1,024, then to 16,384.
    monkeypatch.setattr(mlp, "padded_rows", lambda n_rows: 16384)
    far = fit_mlp(x[:1500], y[:1500], budget, progress=False)
    for a, b in zip(jax.tree_util.tree_leaves(near.params), jax.tree_util.tree_leaves(far.params)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(near.history, far.history, rtol=1e-6)


def test_a_refit_needs_parameters_its_settings_can_continue(fitted):
    x, y, fit = fitted
    with pytest.raises(ValueError, match="widths"):
        refit_mlp(fit.params, x[:1000], y[:1000],
                  MLPTrainSettings(widths=(16, 16), n_members=3), progress=False)
    with pytest.raises(ValueError, match="3 members; the settings have n_members = 2"):
        refit_mlp(fit.params, x[:1000], y[:1000],
                  MLPTrainSettings(widths=(32, 32), n_members=2), progress=False)
    with pytest.raises(ValueError, match="expects 9 features"):
        refit_mlp(fit.params, x[:1000, :8], y[:1000], SETTINGS, progress=False)
    with pytest.raises(ValueError, match="init must be MLPParams"):
        fit_mlp(x[:1000], y[:1000], SETTINGS, progress=False, init={"weights": 1})
    with pytest.raises(ValueError, match="refit_epochs"):
        MLPTrainSettings(refit_epochs=0)
    with pytest.raises(ValueError, match="refit_learning_rate must be finite and > 0"):
        MLPTrainSettings(refit_learning_rate=float("nan"))


@pytest.mark.parametrize("build, message", [
    (lambda: Search("gradient", gradient_learning_rate=float("nan")),
     "gradient_learning_rate must be finite and > 0"),
    (lambda: Search("gradient", gradient_learning_rate=True),
     "gradient_learning_rate must be finite and > 0"),
    (lambda: MLPTrainSettings(support_weight=-1.0), "support_weight must be finite and >= 0"),
    (lambda: MLPTrainSettings(refit_learning_rate=0.0), "refit_learning_rate must be finite"),
    (lambda: flat_settings(move_penalty=float("inf")), "move_penalty must be finite and >= 0"),
])
def test_number_settings_name_themselves_when_bad(build, message):
    with pytest.raises(ValueError, match=message):
        build()


SHARDED_FIT = """
import json, sys
import jax
jax.config.update("jax_num_cpu_devices", 2)
import numpy as np
from jaxmpc.surrogates.mlp import MLPTrainSettings, fit_mlp, member_devices, mlp_predict
rng = np.random.default_rng(1)
x = rng.uniform(-1, 1, size=(3000, 9))
y = 0.08 + 0.01 * (np.sin(2 * x[:, 6]) * x[:, 7] + x[:, 8] ** 2 - 0.3 * x[:, 0])
out = {"dealt": [str(d) for d in member_devices(3)]}
for n_members in (2, 3):  # one member per device, and members that do not divide evenly
    settings = MLPTrainSettings(widths=(32, 32), max_epochs=6, patience=10, batch_size=128,
                                n_members=n_members)
    fits = {n: fit_mlp(x[:2000], y[:2000], settings, progress=False, devices=jax.devices()[:n])
            for n in (1, 2)}
    out[n_members] = {
        "devices": {n: len(fit.params.weights["Dense_0"]["kernel"].sharding.device_set)
                    for n, fit in fits.items()},
        "same_weights": all(np.array_equal(a, b) for a, b in zip(
            jax.tree_util.tree_leaves(fits[1].params.weights),
            jax.tree_util.tree_leaves(fits[2].params.weights))),
        "history": {n: fit.history for n, fit in fits.items()},
        "predictions": {n: jax.jit(jax.vmap(lambda row, p=fit.params: mlp_predict(p, row)))(
                            x[2000:2050]).tolist() for n, fit in fits.items()}}
print(json.dumps(out))
"""


def test_members_trained_side_by_side_on_two_devices_fit_as_on_one(tmp_path):
    """With two CPU devices the ensemble's members are dealt to both and train side by side;
    the fit is the one-device fit, bit for bit, with one member per device (2 members) or an
    uneven deal (3 members)."""
    import json
    import os
    import subprocess
    import sys

    script = tmp_path / "sharded_fit.py"
    script.write_text(SHARDED_FIT)
    from pathlib import Path

    root = str(Path(__file__).resolve().parent.parent)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          env={**os.environ, "XLA_FLAGS": "", "PYTHONPATH": root}, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    dealt = result["dealt"]  # three members, round-robin over the two devices
    assert dealt[0] == dealt[2] != dealt[1]
    for n_members in ("2", "3"):
        fit = result[n_members]
        # Trained on two devices, the fit comes back on one, as the one-device fit does.
        assert fit["devices"] == {"1": 1, "2": 1}
        # Each member runs the same one-member program: the same numbers, to the last bit.
        assert fit["same_weights"], n_members
        assert fit["history"]["2"] == fit["history"]["1"]
        assert fit["predictions"]["2"] == fit["predictions"]["1"]


def test_the_initial_weights_are_one_compiled_program_per_network_and_the_eager_draws():
    """Every fit of one network starts from one compiled init program (kept for the
    process), whose weights are the eager, layer-by-layer draws' to the last bit."""
    from jaxmpc.surrogates.mlp import _Network, _initial_weights

    keys = jax.random.split(jax.random.PRNGKey(5), 2)
    x = jnp.zeros((1, 3))
    init = _initial_weights((4,), "tanh")
    weights = init(keys, x)
    assert _initial_weights((4,), "tanh") is init and init._cache_size() == 1
    init(jax.random.split(jax.random.PRNGKey(6), 2), x)  # another seed: the same program
    assert init._cache_size() == 1
    network = _Network((4,), "tanh")
    eager = jax.vmap(lambda k: network.init(k, x)["params"])(keys)
    for a, b in zip(jax.tree_util.tree_leaves(weights), jax.tree_util.tree_leaves(eager)):
        np.testing.assert_array_equal(a, b)
