import json
from pathlib import Path

import jax
import numpy as np
import pytest

from jaxmpc.excitation import n_segments_used, random_piecewise_constant


def segments(u):
    """(value, duration) of each constant segment of a one-channel signal."""
    change = np.flatnonzero(np.diff(u[:, 0]) != 0) + 1
    starts = np.concatenate([[0], change])
    return u[starts, 0], np.diff(np.concatenate([starts, [u.shape[0]]]))


def test_segments_cover_the_box_with_durations_in_range():
    u = np.asarray(random_piecewise_constant(jax.random.PRNGKey(0), 20000, [0.049], [0.449], 5, 40))
    values, durations = segments(u)
    assert u.min() >= 0.049 and u.max() <= 0.449
    assert np.all(durations[:-1] >= 5) and np.all(durations <= 40)
    assert values.min() < 0.06 and values.max() > 0.44  # the whole box, not a sub-range
    assert n_segments_used(u) == values.size


@pytest.mark.users_compilation  # stored numbers to the last bit
def test_bound_probability_puts_that_share_of_segments_at_the_bounds():
    key = jax.random.PRNGKey(1)
    plain = np.asarray(random_piecewise_constant(key, 40000, [0.049], [0.449], 1, 100))
    zero = np.asarray(random_piecewise_constant(key, 40000, [0.049], [0.449], 1, 100, 0.0))
    np.testing.assert_array_equal(plain, zero)  # q = 0 is the paper's signal, bit for bit
    # ... and that signal is the stored one (tests/data/excitation_q0.json), not only the same
    # code path as the default.
    stored = json.loads((Path(__file__).parent / "data" / "excitation_q0.json").read_text())
    again = np.asarray(random_piecewise_constant(
        jax.random.PRNGKey(stored["key"]), stored["n_samples"], [stored["lo"]], [stored["hi"]],
        stored["min_duration"], stored["max_duration"], stored["bound_probability"]))
    np.testing.assert_array_equal(again[:, 0], stored["u"])
    rich = np.asarray(random_piecewise_constant(key, 40000, [0.049], [0.449], 1, 100, 0.6))
    values, _ = segments(rich)
    at_lo, at_hi = np.mean(values == 0.049), np.mean(values == 0.449)
    # Adjacent segments at the same bound merge, so the share of distinct segments is lower.
    assert 0.2 < at_lo < 0.4 and 0.2 < at_hi < 0.4
    assert np.mean(np.isin(plain, [0.049, 0.449])) == 0.0


@pytest.mark.parametrize("q", [-0.1, 1.5, float("nan")])
def test_bad_bound_probability(q):
    with pytest.raises(ValueError, match="bound_probability"):
        random_piecewise_constant(jax.random.PRNGKey(0), 100, [0.0], [1.0], 1, 10, q)


def test_pulse_train_alternates_gaps_and_pulses_of_the_asked_lengths():
    from jaxmpc.excitation import random_pulse_train

    u = np.asarray(random_pulse_train(jax.random.PRNGKey(2), 30000, [0.049], [0.449],
                                      20, 150, 5, 30, bound_probability=1.0))
    values, durations = segments(u)
    # With every level at a bound the signal is a clean bang-bang pulse train.
    assert set(np.unique(values)) == {0.049, 0.449}
    np.testing.assert_array_equal(values[::2], 0.049)
    assert np.all((durations[1:-1:2] >= 5) & (durations[1:-1:2] <= 30))  # pulses
    assert np.all((durations[2:-1:2] >= 20) & (durations[2:-1:2] <= 150))  # gaps
    mixed = np.asarray(random_pulse_train(jax.random.PRNGKey(2), 30000, [0.049], [0.449],
                                          bound_probability=0.5))
    share_at_bounds = np.mean(np.isin(segments(mixed)[0], [0.049, 0.449]))
    assert 0.35 < share_at_bounds < 0.65
    assert mixed.min() >= 0.049 and mixed.max() <= 0.449


@pytest.mark.parametrize("kwargs, match", [({"min_gap": 0}, "min_gap"),
                                           ({"min_width": 9, "max_width": 5}, "max_width"),
                                           ({"bound_probability": 1.2}, "bound_probability")])
def test_bad_pulse_train_arguments(kwargs, match):
    from jaxmpc.excitation import random_pulse_train

    with pytest.raises(ValueError, match=match):
        random_pulse_train(jax.random.PRNGKey(0), 100, [0.0], [1.0], **kwargs)
