import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.controller import ControllerSettings, make_controller
from jaxmpc.features import moment_features
from jaxmpc.parameterisation import check_knots, interpolation_matrix, piecewise_linear_profile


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
    settings = ControllerSettings(horizon=50, knots=(0, 5, 10, 20), n_moments=3, smoothing=2)
    ctrl = make_controller(settings, lambda params, f: 0.0, [0.0, -1.0], [1.0, 1.0], n_y=1)
    p = rng.uniform(size=(4, 2))
    profile = piecewise_linear_profile(jnp.asarray(p), settings.knots, 50)
    via_matrix = (ctrl.knot_features @ p).T.ravel()
    np.testing.assert_allclose(via_matrix, moment_features(profile, 3, 2), rtol=1e-12)


@pytest.mark.parametrize("knots", [(0, 10, 5), (0, 100), (1, 10), (), (0, 2.5), (0, 5, 5)])
def test_bad_knots(knots):
    with pytest.raises(ValueError, match="knots"):
        check_knots(knots, 100)
