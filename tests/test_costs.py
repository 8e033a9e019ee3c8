"""User-facing cost builders against NumPy formulas, and their errors."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.costs import check_cost, economic_cost, tracking_cost, with_output_bounds

RNG = np.random.default_rng(0)
Y = RNG.normal(size=(20, 2))
U = RNG.normal(size=(20, 3))


def test_tracking_cost_is_the_quadratic_formula():
    r, ur = np.array([0.3, -0.1]), np.array([0.0, 1.0, 2.0])
    expected = np.mean(np.sum((Y - r) ** 2, 1)) + 0.5 * np.mean(np.sum((U - ur) ** 2, 1))
    assert float(tracking_cost(r, 0.5, ur)(jnp.asarray(Y), jnp.asarray(U))) == pytest.approx(
        expected, rel=1e-12)
    no_input = np.mean(np.sum((Y - r) ** 2, 1))
    assert float(tracking_cost(r)(Y, U)) == pytest.approx(no_input, rel=1e-12)


def test_soft_output_bounds_add_the_exterior_penalty_only_outside():
    lo, hi = np.array([-0.5, -np.inf]), np.array([0.5, 0.2])
    base = economic_cost()
    cost = with_output_bounds(base, lo, hi, weight=3.0)
    excess = np.maximum(0, np.maximum(lo - Y, Y - hi))
    expected = float(base(Y, U)) + 3.0 * np.mean(np.sum(excess**2, 1))
    assert float(cost(jnp.asarray(Y), jnp.asarray(U))) == pytest.approx(expected, rel=1e-12)
    inside = np.clip(Y, [-0.5, -1.0], [0.5, 0.2])
    assert float(cost(inside, U)) == pytest.approx(float(base(inside, U)), abs=1e-15)
    upper_only = with_output_bounds(base, hi=hi, weight=3.0)
    assert float(upper_only(Y, U)) == pytest.approx(
        float(base(Y, U)) + 3.0 * np.mean(np.sum(np.maximum(0, Y - hi) ** 2, 1)), rel=1e-12)
    check_cost(cost, 20, 2, 3)


@pytest.mark.parametrize("call, name", [
    (lambda: with_output_bounds(economic_cost(), lo=[1.0], hi=[0.0]), "lo <= hi"),
    (lambda: with_output_bounds(economic_cost(), hi=[np.nan]), "hi"),
    (lambda: with_output_bounds(economic_cost(), hi=[1.0], weight=-1.0), "weight"),
    (lambda: tracking_cost([np.nan]), "reference"),
    (lambda: tracking_cost([0.0], input_weight=-2.0), "input_weight"),
    (lambda: check_cost(lambda y, u: y, 10, 1, 1), "scalar"),
])
def test_bad_cost_arguments_name_themselves(call, name):
    with pytest.raises(ValueError, match=name):
        call()
