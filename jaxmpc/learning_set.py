"""The learning set: rolling windows over recorded ``(y, u)`` reduced to moment features.

For a decision at sample ``k`` (see [`jaxmpc.plant`][jaxmpc.plant] for the index convention):

* past outputs   ``y[k-N+1 .. k]``   (the last ``N`` measurements, ``y[k]`` included),
* past inputs    ``u[k-N .. k-1]``,
* future inputs  ``u[k .. k+N-1]``   (the decision),
* future outputs ``y[k+1 .. k+N]``   (enter the label only).

Valid ``k`` run over ``[N, T-N-1]``, i.e. ``T - 2N`` windows (paper: ``n_r = T - 2N``).
The regressor is ``[phi(y_past), phi(u_past), phi(u_future)]`` ([`regressor`][jaxmpc.learning_set.regressor]), the label
``cost(y_future, u_future)``. The controller builds its regressor with the same function.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from jaxmpc._lazy import jax, jit, jnp
from jaxmpc._checks import (
    MAX_BLOCKS,
    SEED,
    as_signal,
    at_least,
    check_settings,
    interval,
    one_of,
    positive_int,
    setting,
)
from jaxmpc.costs import Cost, check_cost
from jaxmpc.features import MomentFeatures, check_moment_settings, moment_features


class LearningSet(NamedTuple):
    """``features: (n_r, n_features)``, ``labels: (n_r,)``, ``decision_index: (n_r,)`` (k)."""

    features: np.ndarray
    labels: np.ndarray
    decision_index: np.ndarray


def regressor(y_past, u_past, u_future, n_moments: int, smoothing: int, n_subwindows: int = 1):
    """``[phi(y_past), phi(u_past), phi(u_future)]`` for windows ``(N, n_y)``, ``(N, n_u)``."""
    return jnp.concatenate(
        [
            moment_features(y_past, n_moments, smoothing, n_subwindows),
            moment_features(u_past, n_moments, smoothing, n_subwindows),
            moment_features(u_future, n_moments, smoothing, n_subwindows),
        ]
    )


class Split(NamedTuple):
    """Which rows of a learning set are fitted on and which are held out for the fit
    diagnostics: ``train: (n_train,)`` and ``test: (n_test,)`` row indices of the first
    ``n_rows`` rows (the open-loop record's). Rows appended later (the windows of iterative
    learning's closed loops) are training rows: the test rows stay the same in every round,
    so no refit is tested on rows that it or its starting weights were trained on."""

    train: np.ndarray
    test: np.ndarray
    n_rows: int

    def extended(self, n_rows: int) -> "Split":
        """This split for a learning set of ``n_rows >= self.n_rows`` rows whose first
        ``self.n_rows`` are the ones it was made for: the new rows are training rows."""
        if n_rows < self.n_rows:
            raise ValueError(f"a split of {self.n_rows} rows cannot serve a learning set of "
                             f"{n_rows} rows")
        return Split(np.concatenate([self.train, np.arange(self.n_rows, n_rows)]), self.test,
                     n_rows)


def time_block_split(decision_index, horizon: int, test_fraction: float, seed: int,
                     n_blocks: int = 6) -> Split:
    """Contiguous test blocks with a gap: the record's windows are cut into ``n_blocks``
    blocks of consecutive decisions, ``round(test_fraction * n_blocks)`` of them (at least
    one, drawn with ``seed``) are test blocks, and every training window whose samples come
    within ``horizon`` samples of a test window's is dropped. A window at decision ``k``
    covers samples ``k - N .. k + N``, so a training decision is kept only ``> 3N`` samples
    from every test decision: no sample of a test window lies within ``N`` samples of a
    sample of a training window.

    ``decision_index: (n_rows,)`` increasing (a [`LearningSet`][jaxmpc.learning_set.LearningSet]'s). ``ValueError`` when
    the record is too short for the blocks and gaps to leave training and test rows."""
    k = np.asarray(decision_index)
    n_rows = k.size
    positive_int(n_blocks, "n_blocks", minimum=2)
    if not 0.0 < test_fraction < 1.0:
        raise ValueError(f"test_fraction must be in (0, 1); got {test_fraction!r}")
    n_test_blocks = min(n_blocks - 1, max(1, int(round(test_fraction * n_blocks))))
    block = np.minimum(np.arange(n_rows) * n_blocks // max(n_rows, 1), n_blocks - 1)
    test_blocks = np.random.default_rng(seed).choice(n_blocks, n_test_blocks, replace=False)
    is_test = np.isin(block, test_blocks)
    test_k = k[is_test]
    # Distance of each row's decision to the nearest test decision (sorted search).
    where = np.searchsorted(test_k, k)
    before = np.abs(k - test_k[np.clip(where - 1, 0, test_k.size - 1)]) if test_k.size else k
    after = np.abs(test_k[np.clip(where, 0, test_k.size - 1)] - k) if test_k.size else k
    far = np.minimum(before, after) > 3 * horizon
    train, test = np.flatnonzero(~is_test & far), np.flatnonzero(is_test)
    if train.size == 0 or test.size == 0:
        raise ValueError(f"learning.split = 'time_blocks': {n_rows} windows in {n_blocks} "
                         f"blocks leave {train.size} training and {test.size} test windows "
                         f"once the gaps of 3N = {3 * horizon} samples are cut; record more "
                         f"samples or use fewer blocks")
    return Split(train, test, n_rows)


def shuffled_window_split(decision_index, horizon: int, test_fraction: float, seed: int,
                          n_blocks: int = 6) -> Split:
    """The paper's split (``siso_predictor.learn_model``: scikit-learn's
    ``train_test_split(test_size=0.33, random_state=42)``): a random permutation of the
    windows, which overlap at stride 1, so that a test window shares all but one sample with
    its neighbours and the test scores read better than they are. Kept to reproduce the
    paper; ``horizon`` and ``n_blocks`` are not used."""
    train, test = train_test_split(np.asarray(decision_index).size, test_fraction, seed)
    return Split(train, test, train.size + test.size)


def record_ids(decision_index) -> np.ndarray:
    """Which record each row of a learning set comes from, ``(n_rows,)``: rows are appended
    record by record, each in increasing decision order, so a drop of the decision index
    starts the next record ([`jaxmpc.pipeline_steps.concatenated`][jaxmpc.pipeline_steps.concatenated])."""
    k = np.asarray(decision_index)
    return np.concatenate([[0], np.cumsum(np.diff(k) < 0)]).astype(int) if k.size else k


def validation_blocks(decision_index, gap: int, fraction: float, seed: int):
    """Early-stopping rows by time: ``(train, validation)`` row indices among rows whose
    decision indices are ``decision_index: (n,)`` (in record order, [`record_ids`][jaxmpc.learning_set.record_ids]).

    The rows are cut into ``round(1 / fraction)`` (at least 2) contiguous blocks; one, drawn
    with ``seed``, validates; and every other row of the same record whose decision lies
    within ``gap`` samples of a validation row's is left out of both (the gap rule of
    [`time_block_split`][jaxmpc.learning_set.time_block_split]: overlapping windows are near-duplicates of their neighbours,
    so a validation row next to a training row would read low). ``ValueError`` when the
    gap leaves no training rows."""
    k = np.asarray(decision_index)
    n = k.size
    n_blocks = max(2, int(round(1.0 / fraction)))
    block = np.minimum(np.arange(n) * n_blocks // max(n, 1), n_blocks - 1)
    chosen = int(np.random.default_rng(seed).integers(n_blocks))
    is_val = block == chosen
    records = record_ids(k)
    near = np.zeros(n, bool)
    for r in np.unique(records[is_val]):
        rows = records == r
        val_k = np.sort(k[rows & is_val])
        where = np.searchsorted(val_k, k[rows])
        before = np.abs(k[rows] - val_k[np.clip(where - 1, 0, val_k.size - 1)])
        after = np.abs(val_k[np.clip(where, 0, val_k.size - 1)] - k[rows])
        near[rows] = np.minimum(before, after) <= gap
    train, val = np.flatnonzero(~is_val & ~near), np.flatnonzero(is_val)
    if train.size == 0 or val.size == 0:
        raise ValueError(f"validation = 'time_blocks': {n} rows in {n_blocks} blocks leave "
                         f"{train.size} training rows once the gaps of {gap} samples are cut")
    return train, val


#: Which fit the controller uses (``[learning] deploy``).
DEPLOYS = ("scored", "all_rows")

#: The learning-set splits by name (``[learning] split``).
SPLITS = {"time_blocks": time_block_split, "shuffled_windows": shuffled_window_split}


@dataclasses.dataclass(frozen=True)
class LearningSettings:
    """How the learning set is cut and split (``[learning]``).

    Attributes:
        stride: a window every ``stride`` samples.
        test_fraction: share of the windows held out for the fit diagnostics (test MAE, R2).
        split_seed: seeds the draw of the test windows.
        split: ``"time_blocks"`` (contiguous test blocks with a gap of ``N`` samples to every
            training window, [`time_block_split`][jaxmpc.learning_set.time_block_split]) or ``"shuffled_windows"`` (the paper's
            random permutation of overlapping windows, [`shuffled_window_split`][jaxmpc.learning_set.shuffled_window_split], which
            leaks: kept to reproduce the paper).
        n_blocks: blocks the record is cut into for ``"time_blocks"``.
        deploy: the fit the controller uses: ``"scored"`` (the fit on the training rows,
            whose test rows are scored) or ``"all_rows"`` (then refit on every row, the test
            blocks included, with the choices the held-out rows made, such as the MLP's
            epochs; under ``[iterate.check]`` kept only when its check runs do not lose to
            the scored fit's).
    """

    stride: int = setting(1, at_least(1))
    test_fraction: float = setting(0.33, interval(0, 1, "()"))
    split_seed: int = setting(0, SEED)
    split: str = setting("time_blocks", one_of(SPLITS, "a name in ``SPLITS``"))
    n_blocks: int = setting(6, at_least(2, cap=MAX_BLOCKS))
    deploy: str = setting("scored", one_of(DEPLOYS, "one of these"))

    def __post_init__(self):
        check_settings(self)

    def split_rows(self, learning_set: "LearningSet", horizon: int) -> Split:
        """The [`Split`][jaxmpc.learning_set.Split] of ``learning_set``'s rows (windows of ``horizon`` N)."""
        return self.split_indices(learning_set.decision_index, horizon)

    def split_indices(self, decision_index, horizon: int) -> Split:
        """The [`Split`][jaxmpc.learning_set.Split] of the windows at ``decision_index: (n_rows,)`` (increasing),
        before any data exist ([`decision_indices`][jaxmpc.learning_set.decision_indices] gives a record's)."""
        return SPLITS[self.split](decision_index, horizon, self.test_fraction,
                                  self.split_seed, self.n_blocks)


@jit(static_argnums=(3, 4, 5, 6, 7))
def _window_rows(y, u, ks, cost, horizon, n_moments, smoothing, n_subwindows):
    """The features and labels of the windows at decisions ``ks: (chunk,)`` of the record
    ``y: (T, n_y)``, ``u: (T, n_u)``. The record is an argument, not a constant of the
    program: every record of one length (the check runs of a study's rounds) shares one
    compiled program, which the persistent cache also keeps across processes."""
    def one(k):
        y_past = jax.lax.dynamic_slice_in_dim(y, k - horizon + 1, horizon)
        u_past = jax.lax.dynamic_slice_in_dim(u, k - horizon, horizon)
        u_future = jax.lax.dynamic_slice_in_dim(u, k, horizon)
        y_future = jax.lax.dynamic_slice_in_dim(y, k + 1, horizon)
        return (regressor(y_past, u_past, u_future, n_moments, smoothing, n_subwindows),
                cost(y_future, u_future))

    return jax.vmap(one)(ks)


def decision_indices(n_samples: int, horizon: int, stride: int = 1) -> np.ndarray:
    """The decisions ``k`` of a record of ``n_samples`` whose windows of ``horizon`` N
    (``k - N .. k + N``) fit in it, every ``stride`` samples: ``(n_rows,)``."""
    return np.arange(horizon, n_samples - horizon, stride)


def build_learning_set(
    y,
    u,
    horizon: "int | MomentFeatures",
    cost: Cost,
    n_moments: int = 3,
    smoothing: int = 1,
    stride: int = 1,
    chunk: int = 4096,
    n_subwindows: int = 1,
) -> LearningSet:
    """Features and labels from recorded ``y: (T, n_y)`` and ``u: (T, n_u)``.

    ``horizon`` is ``N``, or a [`MomentFeatures`][jaxmpc.features.MomentFeatures] (the controller's
    feature map: its horizon, moments, smoothing and sub-windows replace the arguments).

    Raises:
        ValueError: for data shorter than ``2N + 1``, NaN/inf in the data, mismatched lengths,
            bad moment settings, a stride < 1 or a cost that does not return a scalar.
    """
    y = as_signal(y, "y")
    u = as_signal(u, "u")
    if isinstance(horizon, MomentFeatures):
        horizon, n_moments, smoothing, n_subwindows = dataclasses.astuple(horizon)
    horizon = positive_int(horizon, "horizon (N)")
    stride = positive_int(stride, "stride")
    check_moment_settings(horizon, n_moments, smoothing, n_subwindows)
    if y.shape[0] != u.shape[0]:
        raise ValueError(f"y and u must have the same length; got {y.shape[0]} and {u.shape[0]}")
    if y.shape[0] < 2 * horizon + 1:
        raise ValueError(
            f"data too short: need at least 2N + 1 = {2 * horizon + 1} samples for "
            f"horizon N={horizon}; got {y.shape[0]}"
        )
    check_cost(cost, horizon, y.shape[1], u.shape[1])

    decision_index = decision_indices(y.shape[0], horizon, stride)
    y_j, u_j = jnp.asarray(y), jnp.asarray(u)
    window_settings = (horizon, n_moments, smoothing, n_subwindows)
    features, labels = [], []
    for start in range(0, decision_index.size, chunk):
        ks = decision_index[start : start + chunk]
        # Pad the last chunk to a fixed size so _window_rows compiles once.
        padded = np.pad(ks, (0, chunk - ks.size), mode="edge")
        f, lab = _window_rows(y_j, u_j, jnp.asarray(padded), cost, *window_settings)
        features.append(np.asarray(f)[: ks.size])
        labels.append(np.asarray(lab)[: ks.size])
    features = np.concatenate(features)
    labels = np.concatenate(labels)
    if not np.all(np.isfinite(labels)):
        raise ValueError("cost returned non-finite labels on the learning data")
    return LearningSet(features, labels, decision_index)


def train_test_split(n_rows: int, test_fraction: float, seed: int):
    """Random ``(train_idx, test_idx)`` for a 66/33-style split, from an explicit seed."""
    positive_int(n_rows, "n_rows", minimum=2)
    if not 0.0 < test_fraction < 1.0:
        raise ValueError(f"test_fraction must be in (0, 1); got {test_fraction!r}")
    order = np.random.default_rng(seed).permutation(n_rows)
    n_test = int(round(test_fraction * n_rows))
    return np.sort(order[n_test:]), np.sort(order[:n_test])
