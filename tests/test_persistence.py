import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.controller import make_controller
from jaxmpc.persistence import load_controller, save_controller
from jaxmpc.surrogates import fit_forest, forest_predict, forest_to_jax
from jaxmpc.surrogates.mlp import MLPTrainSettings, fit_mlp, mlp_predict
from helpers import flat_settings

SETTINGS = flat_settings(horizon=20, knots=(0, 4), n_starts=2, n_iterations=6,
                              solver="torczon")


def data(n=1500):
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, size=(n, 9))
    return x, 0.08 + 0.01 * np.sin(x[:, 6]) * x[:, 0]


def surrogates():
    x, y = data()
    forest = forest_to_jax(fit_forest(x, y, n_estimators=3, max_leaf_nodes=40), 0.5)
    mlp = fit_mlp(x, y, MLPTrainSettings(widths=(16,), max_epochs=3, n_members=2,
                                         batch_size=64, spread_weight=0.3),
                  progress=False).params
    return [("forest", forest_predict, forest), ("mlp", mlp_predict, mlp)]


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    out = []
    for kind, predict, params in surrogates():
        controller = make_controller(SETTINGS, predict, 0.049, 0.449, 1)
        path = tmp_path_factory.mktemp(kind) / "controller.npz"
        save_controller(path, controller, params)
        out.append((kind, controller, params, path))
    return out


def test_save_load_gives_identical_decisions(saved):
    rng = np.random.default_rng(1)
    y_past = jnp.asarray(rng.uniform(0, 0.1, size=(20, 1)))
    u_past = jnp.asarray(rng.uniform(0.05, 0.45, size=(20, 1)))
    for kind, controller, params, path in saved:
        loaded, loaded_params = load_controller(path)
        assert loaded.settings == controller.settings
        for a, b in zip(jax.tree_util.tree_leaves(params), jax.tree_util.tree_leaves(loaded_params)):
            np.testing.assert_array_equal(a, b)
        args = (y_past, u_past, controller.initial_guess(), jax.random.PRNGKey(2))
        d0 = jax.jit(controller.decide)(params, *args)
        d1 = jax.jit(loaded.decide)(loaded_params, *args)
        for a, b in zip(d0, d1):
            np.testing.assert_array_equal(a, b)  # bit for bit


def test_truncated_foreign_and_mismatched_files_are_clear_errors(saved, tmp_path):
    _, _, _, path = saved[0]
    raw = path.read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ValueError, match="truncated or not"):
        load_controller(truncated)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    with pytest.raises(ValueError, match="not a jaxmpc controller file"):
        load_controller(foreign)
    with np.load(path) as d:
        contents = {k: d[k] for k in d.files}
    header = json.loads(bytes(contents["__header__"]).decode())

    def rewrite(name, header, **arrays):
        target = tmp_path / name
        np.savez(target, __header__=np.frombuffer(json.dumps(header).encode(), np.uint8),
                 **{**{k: v for k, v in contents.items() if k != "__header__"}, **arrays})
        return target

    with pytest.raises(ValueError, match="format version 99"):
        load_controller(rewrite("version.npz", {**header, "format_version": 99}))
    # Format version 3 (before the method was named): a cost-identification controller.
    version_3 = {k: v for k, v in header.items() if k != "method"}
    old, old_params = load_controller(rewrite("v3.npz", {**version_3, "format_version": 3}))
    new, new_params = load_controller(path)
    assert old.settings == new.settings
    assert jax.tree_util.tree_all(jax.tree_util.tree_map(
        lambda a, b: bool(np.array_equal(a, b)), old_params, new_params))
    with pytest.raises(ValueError, match="array 'centers' has shape"):
        load_controller(rewrite("shape.npz", header, centers=np.zeros((2, 9))))
    with pytest.raises(ValueError, match="not found"):
        load_controller(tmp_path / "missing.npz")


def test_an_aligned_profile_is_saved_and_loaded(tmp_path):
    import dataclasses

    settings = flat_settings(horizon=20, knots=(0, 5, 10, 15), profile="constant")
    settings = dataclasses.replace(settings, profile=dataclasses.replace(settings.profile,
                                                                         aligned=True))
    x, y = data()
    params = forest_to_jax(fit_forest(x, y, n_estimators=2, max_leaf_nodes=10), 0.5)
    path = tmp_path / "controller.npz"
    save_controller(path, make_controller(settings, forest_predict, 0.049, 0.449, 1), params)
    loaded, _ = load_controller(path)
    assert loaded.settings == settings and loaded.n_phases == 5
    np.testing.assert_array_equal(loaded.planner.shift, settings.profile.shifts())
