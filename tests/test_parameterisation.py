import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.controller import make_controller
from jaxmpc.features import moment_features
from jaxmpc.parameterisation import check_knots, interpolation_matrix, piecewise_linear_profile
from helpers import flat_settings


def test_profile_passes_through_knots_and_is_constant_after_the_last():
    p = jnp.array([[0.1, 1.0], [0.4, 2.0], [0.2, 0.0]])
    u = np.asarray(piecewise_linear_profile(p, (0, 5, 10), 20))
    np.testing.assert_allclose(u[[0, 5, 10]], p)
    np.testing.assert_allclose(u[10:], np.tile(p[2], (10, 1)))
    np.testing.assert_allclose(u[2, 0], 0.1 + 2 / 5 * 0.3)


def test_shifted_matrix_is_the_profile_one_sample_later():
    a0, a1 = interpolation_matrix((0, 10), 30), interpolation_matrix((0, 10), 30, offset=1)
    np.testing.assert_allclose(a1[:-1], a0[1:])


def test_knot_features_are_linear_in_knot_values(rng):
    settings = flat_settings(horizon=50, knots=(0, 5, 10, 20), n_moments=3, smoothing=2)
    ctrl = make_controller(settings, lambda params, f: 0.0, [0.0, -1.0], [1.0, 1.0], n_y=1)
    p = rng.uniform(size=(4, 2))
    profile = piecewise_linear_profile(jnp.asarray(p), settings.profile.knots, 50)
    via_matrix = (ctrl.knot_features @ p).T.ravel()
    np.testing.assert_allclose(via_matrix, moment_features(profile, 3, 2), rtol=1e-12)


@pytest.mark.parametrize("knots", [(0, 10, 5), (0, 100), (1, 10), (), (0, 2.5), (0, 5, 5)])
def test_bad_knots(knots):
    with pytest.raises(ValueError, match="knots"):
        check_knots(knots, 100)


def test_constant_profile_holds_each_knot_value_until_the_next_knot():
    p = jnp.array([[0.1], [0.4], [0.2]])
    u = np.asarray(piecewise_linear_profile(p, (0, 5, 15), 20, kind="constant"))[:, 0]
    np.testing.assert_allclose(u, [0.1] * 5 + [0.4] * 10 + [0.2] * 5)
    a0 = interpolation_matrix((0, 5, 15), 20, kind="constant")
    a1 = interpolation_matrix((0, 5, 15), 20, offset=1, kind="constant")
    np.testing.assert_allclose(a1[:-1], a0[1:])
    np.testing.assert_allclose(a0.sum(axis=1), 1.0)


def test_knot_features_of_a_block_profile_with_subwindows(rng):
    knots = tuple(range(0, 50, 5))
    settings = flat_settings(horizon=50, knots=knots, n_moments=2, n_subwindows=5,
                                  profile="constant")
    ctrl = make_controller(settings, lambda params, f: 0.0, [0.0], [1.0], n_y=1)
    assert ctrl.n_features == 2 * 5 * 3
    p = rng.uniform(size=(10, 1))
    profile = piecewise_linear_profile(jnp.asarray(p), knots, 50, kind="constant")
    np.testing.assert_allclose((ctrl.knot_features @ p).T.ravel(),
                               moment_features(profile, 2, 1, 5), rtol=1e-12, atol=1e-14)


def test_bad_profile_kind():
    with pytest.raises(ValueError, match="profile"):
        flat_settings(profile="cubic")
