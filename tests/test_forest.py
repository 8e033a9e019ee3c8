import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.surrogates import fit_forest, forest_predict, forest_to_jax


def data(rng, n=3000, d=9):
    x = rng.normal(size=(n, d))
    y = np.sin(2 * x[:, 0]) * x[:, 1] + np.abs(x[:, 2]) + 0.1 * rng.normal(size=n)
    return x, y


def predict_rows(params, rows):
    return np.asarray(jax.jit(jax.vmap(lambda f: forest_predict(params, f)))(jnp.asarray(rows)))


@pytest.mark.parametrize("n_clusters", [1, 3])
def test_jax_forest_equals_sklearn_on_every_test_row(rng, n_clusters):
    x, y = data(rng)
    model = fit_forest(x[:2000], y[:2000], n_estimators=12, max_leaf_nodes=300,
                       n_clusters=n_clusters, seed=0)
    params = forest_to_jax(model)
    np.testing.assert_allclose(predict_rows(params, x[2000:]), model.predict(x[2000:]),
                               rtol=1e-12, atol=1e-12)
    if n_clusters == 1:
        direct = model.forests[0].predict(x[2000:])
        np.testing.assert_allclose(predict_rows(params, x[2000:]), direct, rtol=1e-12)
    else:
        # The routing against scikit-learn's own KMeans.predict and each cluster's own
        # forest, not against the library's cluster_of.
        routed = model.kmeans.predict(x[2000:])
        assert len(set(routed)) == n_clusters
        direct = np.empty(routed.size)
        for c in range(n_clusters):  # each cluster's rows through its own forest, at once
            direct[routed == c] = model.forests[c].predict(x[2000:][routed == c])
        np.testing.assert_allclose(predict_rows(params, x[2000:]), direct, rtol=1e-12)


def test_points_exactly_on_and_next_to_thresholds(rng):
    x, y = data(rng, n=1500, d=3)
    model = fit_forest(x, y, n_estimators=5, max_leaf_nodes=100)
    params = forest_to_jax(model)
    tree = model.forests[0].estimators_[0].tree_
    internal = np.flatnonzero(tree.children_left >= 0)[:40]
    rows = []
    for node in internal:
        thr = tree.threshold[node]
        for v in (thr, np.nextafter(np.float32(thr), np.float32(np.inf)),
                  np.nextafter(np.float32(thr), np.float32(-np.inf))):
            row = x[node % len(x)].copy()
            row[tree.feature[node]] = v
            rows.append(row)
    rows = np.asarray(rows)
    np.testing.assert_allclose(predict_rows(params, rows), model.predict(rows), rtol=1e-12)


def test_deep_trees_are_walked_to_the_leaves(rng):
    x, y = data(rng, n=5000)
    model = fit_forest(x, y, n_estimators=3, max_leaf_nodes=1200)
    params = forest_to_jax(model)
    assert params.depth >= 20
    np.testing.assert_allclose(predict_rows(params, x[:500]), model.predict(x[:500]), rtol=1e-12)


def test_bad_fit_inputs(rng):
    x, y = data(rng, n=100)
    with pytest.raises(ValueError, match="labels contains NaN"):
        fit_forest(x, np.where(np.arange(100) == 3, np.nan, y))
    with pytest.raises(ValueError, match="same number of rows"):
        fit_forest(x, y[:-1])
    with pytest.raises(ValueError, match="n_estimators"):
        fit_forest(x, y, n_estimators=0)


def test_spread_weight_adds_the_std_over_trees(rng):
    x, y = data(rng, n=1500)
    model = fit_forest(x[:1000], y[:1000], n_estimators=7, max_leaf_nodes=100)
    per_tree = np.stack([t.predict(x[1000:].astype(np.float32)) for t in
                         model.forests[0].estimators_])
    params = forest_to_jax(model, spread_weight=0.7)
    np.testing.assert_allclose(predict_rows(params, x[1000:]),
                               per_tree.mean(0) + 0.7 * per_tree.std(0), rtol=1e-10)
    with pytest.raises(ValueError, match="spread_weight"):
        forest_to_jax(model, spread_weight=-1.0)
