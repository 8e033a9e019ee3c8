import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.controller import make_controller
from jaxmpc.features import moment_features
from jaxmpc.parameterisation import (InputProfile, check_knots, interpolation_matrix,
                                     piecewise_linear_profile)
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
    via_matrix = (ctrl.knot_features[0] @ p).T.ravel()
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
    np.testing.assert_allclose((ctrl.knot_features[0] @ p).T.ravel(),
                               moment_features(profile, 2, 1, 5), rtol=1e-12, atol=1e-14)


def test_bad_profile_kind():
    with pytest.raises(ValueError, match="profile"):
        flat_settings(profile="cubic")


def test_aligned_blocks_stay_at_the_same_instants_and_their_shift_is_exact(rng):
    # The reference: a sequence of block values on the absolute time grid (block j holds
    # samples [5 j, 5 j + 5)); the plan at sample k is that sequence seen from k. An aligned
    # profile at phase k mod 5 must reproduce it, and its shift must give the plan at k + 1.
    horizon, width = 30, 5
    profile = InputProfile(horizon, tuple(range(0, horizon, width)), "constant", aligned=True)
    assert profile.n_phases == width
    blocks = rng.uniform(size=40)
    absolute = np.repeat(blocks, width)

    def plan_at(k):  # the knot values of the absolute sequence seen from sample k
        return blocks[k // width: k // width + profile.n_knots][:, None]

    for k in range(3 * width):
        phase = k % width
        u = profile.matrix(phase=phase) @ plan_at(k)
        seen = absolute[k: k + horizon]
        held = horizon - phase  # the last `phase` samples hold the last block's value
        np.testing.assert_array_equal(u[:held, 0], seen[:held])
        np.testing.assert_array_equal(u[held:, 0], plan_at(k)[-1, 0])
        shifted = profile.shift(phase) @ plan_at(k)
        np.testing.assert_array_equal(shifted[:-1], plan_at(k + 1)[:-1])
        if phase < width - 1:  # within a block the plan is the same plan
            np.testing.assert_array_equal(shifted, plan_at(k))
    np.testing.assert_array_equal(profile.matrices()[0], profile.matrix())
    np.testing.assert_array_equal(profile.shifts()[3], profile.shift(3))


def test_a_fixed_block_grid_shifts_to_itself_and_has_one_phase():
    # Why the aligned profile exists: blocks of 5 delayed by one sample are the same blocks,
    # so the fixed grid's warm start never moves a planned pulse closer.
    profile = InputProfile(30, tuple(range(0, 30, 5)), "constant")
    assert profile.n_phases == 1
    np.testing.assert_array_equal(profile.shift(), np.eye(6))
    np.testing.assert_array_equal(profile.shifts(), np.eye(6)[None])


@pytest.mark.parametrize("kwargs, match", [
    ({"knots": (0, 5, 10), "kind": "linear", "aligned": True}, "aligned needs kind='constant'"),
    ({"knots": (0, 5, 15), "kind": "constant", "aligned": True}, "one width"),
    ({"knots": (0, 1, 2), "kind": "constant", "aligned": True}, "b >= 2"),
    ({"knots": (0, 5, 10), "kind": "constant", "aligned": 1}, "aligned must be true or false"),
])
def test_bad_aligned_profiles_name_themselves(kwargs, match):
    with pytest.raises(ValueError, match=match):
        InputProfile(20, **kwargs)


@pytest.mark.parametrize("phase", [-1, 5, 1.0, "0"])
def test_a_phase_outside_the_profile_is_a_clear_error(phase):
    profile = InputProfile(20, (0, 5, 10, 15), "constant", aligned=True)
    with pytest.raises(ValueError, match="phase must be an integer in \\[0, 5\\)"):
        profile.matrix(phase=phase)


def test_the_controller_features_follow_the_aligned_phase(rng):
    knots = tuple(range(0, 50, 5))
    settings = flat_settings(horizon=50, knots=knots, n_moments=2, n_subwindows=5,
                             profile="constant")
    settings = dataclasses.replace(settings, profile=dataclasses.replace(settings.profile,
                                                                         aligned=True))
    ctrl = make_controller(settings, lambda params, f: 0.0, [0.0], [1.0], n_y=1)
    p = jnp.asarray(rng.uniform(size=(10, 1)))
    past = jnp.zeros(2 * 5 * 2)
    for phase in range(5):
        profile = jnp.asarray(settings.profile.matrix(phase=phase)) @ p
        np.testing.assert_allclose(ctrl.regressor_of(p.reshape(-1), past, phase)[past.size:],
                                   moment_features(profile, 2, 1, 5), rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(ctrl.warm_start(p, phase),
                                      settings.profile.shift(phase) @ p)
    with pytest.raises(ValueError, match="phase must be an integer in \\[0, 5\\)"):
        ctrl.decide(None, jnp.zeros((50, 1)), jnp.zeros((50, 1)), p, jax.random.PRNGKey(0),
                    phase=5)
