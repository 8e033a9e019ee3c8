import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.costs import economic_cost
from jaxmpc.learning_set import build_learning_set, regressor, train_test_split


def test_windows_and_labels_follow_the_index_convention(rng):
    T, N = 90, 10
    y, u = rng.normal(size=(T, 1)), rng.uniform(size=(T, 1))
    ls = build_learning_set(y, u, N, economic_cost(0.5), n_moments=3, stride=2, chunk=7)
    np.testing.assert_array_equal(ls.decision_index, np.arange(N, T - N, 2))
    for row, k in enumerate(ls.decision_index):
        expected = regressor(jnp.asarray(y[k - N + 1 : k + 1]), jnp.asarray(u[k - N : k]),
                             jnp.asarray(u[k : k + N]), 3, 1)
        np.testing.assert_allclose(ls.features[row], expected, rtol=1e-12)
        y_future = y[k + 1 : k + N + 1, 0]
        assert ls.labels[row] == pytest.approx(-(y_future.mean() + 0.5 * y_future[-1]))
    assert len(ls.labels) == len(np.arange(N, T - N, 2))


def test_user_cost_is_used(rng):
    y, u = rng.normal(size=(50, 2)), rng.uniform(size=(50, 1))
    ls = build_learning_set(y, u, 5, lambda yf, uf: jnp.sum(yf[:, 1] * uf[:, 0]))
    k = ls.decision_index[3]
    assert ls.labels[3] == pytest.approx(np.sum(y[k + 1 : k + 6, 1] * u[k : k + 5, 0]))
    assert ls.features.shape[1] == 3 * (2 + 2)


def test_bad_data_is_a_clear_error(rng):
    y, u = rng.normal(size=(30, 1)), rng.uniform(size=(30, 1))
    with pytest.raises(ValueError, match="too short"):
        build_learning_set(y, u, 15, economic_cost())
    y_nan = y.copy()
    y_nan[4] = np.nan
    with pytest.raises(ValueError, match="y contains NaN"):
        build_learning_set(y_nan, u, 5, economic_cost())
    u_inf = u.copy()
    u_inf[2] = np.inf
    with pytest.raises(ValueError, match="u contains NaN or inf"):
        build_learning_set(y, u_inf, 5, economic_cost())
    with pytest.raises(ValueError, match="same length"):
        build_learning_set(y, u[:-1], 5, economic_cost())
    with pytest.raises(ValueError, match="scalar"):
        build_learning_set(y, u, 5, lambda yf, uf: yf[:, 0])
    with pytest.raises(ValueError, match="n_moments"):
        build_learning_set(y, u, 5, economic_cost(), n_moments=0)
    with pytest.raises(ValueError, match="stride"):
        build_learning_set(y, u, 5, economic_cost(), stride=0)


def test_split_is_reproducible_and_disjoint():
    a_train, a_test = train_test_split(100, 0.33, 7)
    b_train, b_test = train_test_split(100, 0.33, 7)
    np.testing.assert_array_equal(a_test, b_test)
    assert len(a_test) == 33 and not set(a_train) & set(a_test)
