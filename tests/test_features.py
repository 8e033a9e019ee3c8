import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.features import check_moment_settings, moment_features, moment_matrix


def numpy_moments(s, m, smoothing):
    """Reference: explicit loops."""
    out = []
    for c in range(s.shape[1]):
        x = [np.mean(s[i : i + smoothing, c]) for i in range(s.shape[0] - smoothing + 1)]
        for j in range(m):
            out.append(sum(x) / len(x))
            x = [x[i + 1] - x[i] for i in range(len(x) - 1)]
    return np.array(out)


@pytest.mark.parametrize("m, smoothing", [(1, 1), (3, 1), (4, 5)])
def test_moment_features_match_numpy_loop(rng, m, smoothing):
    s = rng.normal(size=(50, 2))
    np.testing.assert_allclose(moment_features(jnp.asarray(s), m, smoothing),
                               numpy_moments(s, m, smoothing), rtol=1e-12, atol=1e-14)


def test_moment_matrix_is_the_same_linear_map(rng):
    s = rng.normal(size=(40, 3))
    w = np.asarray(moment_matrix(40, 3, 2))
    np.testing.assert_allclose((w @ s).T.ravel(), moment_features(jnp.asarray(s), 3, 2),
                               rtol=1e-12, atol=1e-14)


def test_first_difference_mean_telescopes(rng):
    s = rng.normal(size=(30, 1))
    assert float(moment_features(jnp.asarray(s), 2)[1]) == pytest.approx((s[-1, 0] - s[0, 0]) / 29)


@pytest.mark.parametrize("m, smoothing, horizon", [(0, 1, 10), (3, 0, 10), (5, 8, 10)])
def test_bad_moment_settings(m, smoothing, horizon):
    with pytest.raises(ValueError, match="n_moments|smoothing|horizon"):
        check_moment_settings(horizon, m, smoothing)
