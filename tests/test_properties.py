"""Property-based tests (hypothesis) of the building blocks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from jaxmpc.features import moment_features
from jaxmpc.optimisers.torczon import torczon
from jaxmpc.parameterisation import piecewise_linear_profile
from jaxmpc.surrogates import fit_forest, forest_predict, forest_to_jax

SETTINGS = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)


@SETTINGS
@given(value=finite, n=st.integers(5, 40), m=st.integers(1, 4))
def test_constant_signal_has_zero_difference_features(value, n, m):
    f = np.asarray(moment_features(jnp.full((n, 1), value), m))
    np.testing.assert_allclose(f[0], value, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(f[1:], 0.0, atol=1e-12)


@SETTINGS
@given(a=arrays(np.float64, (20, 2), elements=finite), b=arrays(np.float64, (20, 2),
                                                                 elements=finite),
       alpha=finite, smoothing=st.integers(1, 4))
def test_moment_features_are_linear(a, b, alpha, smoothing):
    lhs = moment_features(jnp.asarray(a + alpha * b), 3, smoothing)
    rhs = moment_features(jnp.asarray(a), 3, smoothing) + alpha * moment_features(
        jnp.asarray(b), 3, smoothing)
    np.testing.assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-9)


@st.composite
def knots_and_values(draw):
    horizon = draw(st.integers(5, 60))
    inner = draw(st.lists(st.integers(1, horizon - 1), max_size=4, unique=True))
    knots = (0, *sorted(inner))
    values = draw(arrays(np.float64, (len(knots), 2), elements=st.floats(0.049, 0.449)))
    return horizon, knots, values


@SETTINGS
@given(problem=knots_and_values())
def test_profile_passes_through_knots_and_stays_in_the_box(problem):
    horizon, knots, values = problem
    u = np.asarray(piecewise_linear_profile(jnp.asarray(values), knots, horizon))
    np.testing.assert_allclose(u[list(knots)], values, rtol=1e-12)
    assert np.all(u >= 0.049 - 1e-12) and np.all(u <= 0.449 + 1e-12)


_TORCZON = jax.jit(torczon, static_argnums=(0, 5))


def bumpy(x, c):
    return jnp.sum((x - c) ** 2) + 0.3 * jnp.sum(jnp.sin(7 * x))


@SETTINGS
@given(c=arrays(np.float64, 3, elements=st.floats(-3, 3)),
       x0=arrays(np.float64, 3, elements=st.floats(-1, 1)),
       n_iter=st.sampled_from([0, 1, 4, 15]), step=st.floats(0.01, 1.0))
def test_torczon_stays_in_the_box_and_never_worsens_its_start(c, x0, n_iter, step):
    lo, hi = -jnp.ones(3), jnp.ones(3)
    result = _TORCZON(bumpy, jnp.asarray(x0), jnp.asarray(c), lo, hi, n_iter, step)
    x = np.asarray(result.x)
    assert np.all(x >= -1.0) and np.all(x <= 1.0)
    assert float(result.f) <= float(bumpy(jnp.asarray(x0), jnp.asarray(c))) + 1e-12
    assert float(result.f) == pytest.approx(float(bumpy(result.x, jnp.asarray(c))), rel=1e-12)


_rng = np.random.default_rng(5)
_X = _rng.normal(size=(800, 4))
_Y = np.sin(_X[:, 0]) + _X[:, 1] * _X[:, 2]
_MODEL = fit_forest(_X, _Y, n_estimators=4, max_leaf_nodes=60)
_PARAMS = forest_to_jax(_MODEL)
_PREDICT = jax.jit(jax.vmap(lambda f: forest_predict(_PARAMS, f)))
_THRESHOLDS = np.concatenate([t.tree_.threshold[t.tree_.children_left >= 0]
                              for t in _MODEL.forests[0].estimators_])


@SETTINGS
@given(rows=arrays(np.float64, (8, 4), elements=st.floats(-4, 4)),
       snap=st.lists(st.integers(0, len(_THRESHOLDS) - 1), min_size=8, max_size=8),
       column=st.integers(0, 3))
def test_jax_forest_equals_sklearn_including_points_on_thresholds(rows, snap, column):
    rows = rows.copy()
    rows[:, column] = _THRESHOLDS[snap]  # exactly on some split thresholds
    np.testing.assert_allclose(np.asarray(_PREDICT(jnp.asarray(rows))), _MODEL.predict(rows),
                               rtol=1e-12, atol=1e-12)
