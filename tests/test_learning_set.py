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


def window_samples(k, horizon):
    """The samples a window at decision ``k`` covers: ``k - N .. k + N``."""
    return np.arange(k - horizon, k + horizon + 1)


def nearest_gap(train_k, test_k, horizon) -> int:
    """The smallest distance between a sample of a test window and one of a training
    window (the windows' spans, not their decisions)."""
    if not len(train_k) or not len(test_k):
        return np.iinfo(int).max
    train_lo, train_hi = train_k - horizon, train_k + horizon
    test_lo, test_hi = test_k - horizon, test_k + horizon
    gaps = np.maximum(test_lo[:, None] - train_hi[None, :], train_lo[None, :] - test_hi[:, None])
    return int(gaps.min())


@pytest.mark.parametrize("n_rows, horizon, stride, seed", [(2460, 20, 1, 0), (5000, 50, 3, 4),
                                                           (900, 10, 1, 11)])
def test_time_blocks_keep_a_gap_of_n_samples_between_test_and_training_windows(
        n_rows, horizon, stride, seed):
    from jaxmpc.learning_set import time_block_split

    k = horizon + stride * np.arange(n_rows)
    split = time_block_split(k, horizon, 0.33, seed)
    assert not set(split.train) & set(split.test)
    # No sample of a test window lies within N samples of a sample of a training window.
    assert nearest_gap(k[split.train], k[split.test], horizon) > horizon
    # Contiguous test blocks: 2 of 6, each a run of consecutive rows.
    runs = np.split(split.test, np.flatnonzero(np.diff(split.test) != 1) + 1)
    assert len(runs) <= 2 and abs(split.test.size / n_rows - 2 / 6) < 0.01
    # The gaps cost at most 3N / stride training rows on each side of a test block.
    assert split.train.size >= n_rows - split.test.size - 4 * (3 * horizon // stride + 1)


def test_the_shuffled_split_is_the_papers_and_leaks():
    from jaxmpc.learning_set import shuffled_window_split

    k = 20 + np.arange(2460)
    split = shuffled_window_split(k, 20, 0.33, 42)
    train, test = train_test_split(2460, 0.33, 42)
    np.testing.assert_array_equal(split.train, train)
    np.testing.assert_array_equal(split.test, test)
    assert nearest_gap(k[split.train], k[split.test], 20) < 0  # overlapping windows


def test_a_record_too_short_for_the_gaps_is_an_error():
    from jaxmpc.learning_set import time_block_split

    with pytest.raises(ValueError, match="learning.split = 'time_blocks': 120 windows in 6 "
                                         "blocks leave 0 training"):
        time_block_split(20 + np.arange(120), 20, 0.33, 0)


def test_the_test_rows_stay_fixed_and_apart_through_three_iterative_rounds(monkeypatch):
    # Three rounds of collection loops (their windows appended to the learning set): every
    # refit is scored on the open-loop record's test rows, and trains on none of them or
    # their neighbours within N samples.
    import jaxmpc.iterate as iterate
    from jaxmpc.config import config_from_dict
    from jaxmpc.pipeline import collect_data, fit_surrogate, iterate_learning, prepare
    from test_experiment import TINY

    table = dict(TINY, learning={}, iterate={"rounds": 3, "n_states": 1, "t_final": 1.0})
    setup = prepare(config_from_dict(table))
    assert setup.config.learning.split == "time_blocks"  # the default
    data = collect_data(setup, progress=False)
    horizon, k = 20, data.learning_set.decision_index
    first = fit_surrogate(data.learning_set, setup, data.split)
    splits, real_fit = [], iterate.fit_surrogate

    def recording(learning_set, setup, split, progress=False, init=None):
        splits.append(split.extended(learning_set.labels.size))
        return real_fit(learning_set, setup, split, progress, init)

    monkeypatch.setattr(iterate, "fit_surrogate", recording)
    new_data, last = iterate_learning(setup, data, first, progress=False)
    assert len(splits) == 3 and [r.kept for r in new_data.rounds] == [True] * 3
    n_open = k.size
    for split in [data.split.extended(n_open)] + splits:
        np.testing.assert_array_equal(split.test, data.split.test)
        open_train = split.train[split.train < n_open]
        assert nearest_gap(k[open_train], k[split.test], horizon) > horizon
    assert splits[-1].train.size == data.split.train.size + sum(
        r.windows_added for r in new_data.rounds)
    np.testing.assert_array_equal(last.test_true, first.test_true)


def test_early_stopping_rows_are_a_block_of_time_with_the_gap_kept():
    from jaxmpc.learning_set import validation_blocks

    # Two records (the excitation's, then a closed loop's), decisions at stride 1.
    k = np.concatenate([np.arange(20, 980), np.arange(20, 300)])
    train, val = validation_blocks(k, gap=30, fraction=0.15, seed=3)
    assert np.all(np.diff(val) == 1)  # one contiguous block of rows
    records = np.concatenate([np.zeros(960, int), np.ones(280, int)])
    for r in (0, 1):
        v, t = k[val][records[val] == r], k[train][records[train] == r]
        if v.size and t.size:
            assert np.min(np.abs(t[:, None] - v[None, :])) > 30  # the gap to every row
    assert np.intersect1d(train, val).size == 0 and train.size > 0.6 * k.size
    with pytest.raises(ValueError, match="training rows"):
        validation_blocks(np.arange(20), gap=50, fraction=0.5, seed=0)


@pytest.mark.slow  # three guarded rounds of an MLP, each fitted twice and checked twice
def test_the_deployed_fit_sees_every_row_and_the_scored_fit_no_test_row_over_three_rounds(
        monkeypatch):
    """[learning] deploy = "all_rows" with the MLP's early stopping by time: in every round
    the scored fit (and every fit it continues from) trains on no test row, its early-stopping
    rows keep the gap to its training rows, and the deployed fit trains on every row."""
    import dataclasses

    import jaxmpc.surrogates.mlp as mlp
    from jaxmpc.config import config_from_dict
    from jaxmpc.pipeline import train
    from jaxmpc.surrogates import SURROGATES
    from test_experiment import TINY_MLP

    table = dict(TINY_MLP, learning={"deploy": "all_rows"},
                 surrogate={"kind": "mlp", "mlp": dict(TINY_MLP["surrogate"]["mlp"],
                                                       validation="time_blocks",
                                                       batch_size=32)},
                 iterate={"rounds": 3, "n_states": 1, "t_final": 1.0, "warm_start": True,
                          "check": {"n_states": 1, "t_final": 1.0}})
    calls, blocks, kind = [], [], SURROGATES["mlp"]
    real_blocks = mlp.validation_blocks

    def spy_blocks(time, gap, fraction, seed):
        train, val = real_blocks(time, gap, fraction, seed)
        blocks.append((np.asarray(time), gap, train, val))
        return train, val

    def spy(fit, refit):
        def wrapped(*args, **kwargs):
            features = args[1] if refit else args[0]
            settings = args[3] if refit else args[2]
            fitted = fit(*args, **kwargs)
            calls.append({"rows": {row.tobytes() for row in np.asarray(features)},
                          "deployed": settings.validation == "none", "params": fitted.params,
                          "init": args[0] if refit else None})
            return fitted
        return wrapped

    monkeypatch.setattr(mlp, "validation_blocks", spy_blocks)
    monkeypatch.setitem(SURROGATES, "mlp", dataclasses.replace(
        kind, fit=spy(kind.fit, False), refit=spy(kind.refit, True)))
    trained = train(config_from_dict(table))
    data = trained.data
    every = {row.tobytes() for row in data.learning_set.features}
    test = {row.tobytes() for row in data.learning_set.features[data.split.test]}
    scored = [c for c in calls if not c["deployed"]]
    deployed = [c for c in calls if c["deployed"]]
    assert len(scored) == len(deployed) == 4  # the first fit and three rounds
    scored_params = [id(c["params"]) for c in scored]
    for c in scored:
        assert not (c["rows"] & test)  # no test row, nor any row of the gaps
        assert c["init"] is None or id(c["init"]) in scored_params  # a scored lineage
    assert deployed[0]["rows"] >= test  # the first deployed fit: the test blocks too
    kept_rounds = [r for r in data.rounds if r.round > 0 and r.kept]
    if kept_rounds:  # the kept learning set's rows, every one, trained the deployed fit
        assert any(c["rows"] >= every for c in deployed)
    for time, gap, train_rows, val_rows in blocks:  # early stopping by time, the gap kept
        records = np.concatenate([[0], np.cumsum(np.diff(time) < 0)])
        for r in np.unique(records[val_rows]):
            t = time[train_rows][records[train_rows] == r]
            v = time[val_rows][records[val_rows] == r]
            if t.size:
                assert np.min(np.abs(t[:, None] - v[None, :])) > gap
    assert blocks and all(r.deployed in ("scored", "all_rows") for r in data.rounds)
    assert trained.fitted.metrics["mae"] is not None
    # The deployed fit's training error: its own predictions on every row it learned from
    # (the scored fit has none; the check may have kept either).
    from jaxmpc.pipeline_steps import fit_all_rows

    assert (trained.fitted.train_mae is None) == (trained.fitted.deployed == "scored")
    deployed = fit_all_rows(data.learning_set, trained.setup, trained.fitted)
    predicted = trained.setup.method.predict_rows(trained.setup, deployed.params,
                                                  data.learning_set.features)
    assert deployed.deployed == "all_rows" and deployed.metrics == trained.fitted.metrics
    assert deployed.train_mae == pytest.approx(float(np.mean(np.abs(
        np.ravel(predicted) - np.ravel(data.learning_set.labels)))), rel=1e-6)
