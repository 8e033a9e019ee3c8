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


@pytest.mark.parametrize("m, smoothing, n_sub", [(2, 1, 5), (3, 2, 4), (1, 1, 50)])
def test_subwindow_moments_match_numpy_loop_per_part(rng, m, smoothing, n_sub):
    s = rng.normal(size=(100, 2))
    length = 100 // n_sub
    expected = np.concatenate([
        np.concatenate([numpy_moments(s[i * length:(i + 1) * length, c:c + 1], m, smoothing)
                        for i in range(n_sub)])
        for c in range(2)])  # channel-major, then sub-window, then moment
    got = moment_features(jnp.asarray(s), m, smoothing, n_sub)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)
    w = np.asarray(moment_matrix(100, m, smoothing, n_sub))
    assert w.shape == (n_sub * m, 100)
    np.testing.assert_allclose((w @ s).T.ravel(), got, rtol=1e-12, atol=1e-13)


def test_subwindows_tell_an_early_pulse_from_a_late_one():
    early, late = np.zeros((100, 1)), np.zeros((100, 1))
    early[:15], late[80:95] = 1.0, 1.0
    whole = [moment_features(jnp.asarray(x), 1) for x in (early, late)]
    np.testing.assert_allclose(whole[0], whole[1])  # the paper's mean cannot tell them apart
    parts = [np.asarray(moment_features(jnp.asarray(x), 1, 1, 10)) for x in (early, late)]
    assert parts[0][0] == 1.0 and parts[1][0] == 0.0 and parts[1][8] == 1.0


@pytest.mark.parametrize("horizon, m, n_sub, match", [(100, 2, 3, "divide"), (100, 3, 50, "short"),
                                                      (100, 2, 0, "n_subwindows")])
def test_bad_subwindow_settings(horizon, m, n_sub, match):
    with pytest.raises(ValueError, match=match):
        check_moment_settings(horizon, m, 1, n_sub)
