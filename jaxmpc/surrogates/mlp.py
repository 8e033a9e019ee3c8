"""Smooth MLP cost surrogate (flax + optax), behind the same ``predict(params, features)``.

A forest is piecewise constant, so only a derivative-free search can use it. An MLP with a
smooth activation gives a differentiable cost of the regressor, hence of the knot values, so a
wide multi-start search can be polished with gradients ([`jaxmpc.optimisers.gradient`][jaxmpc.optimisers.gradient]).

Inputs and labels are standardised with statistics of the training rows; the statistics live
in [`MLPParams`][jaxmpc.surrogates.mlp.MLPParams] with the network weights, so prediction needs nothing else.

The surrogate is a small *deep ensemble*: ``n_members`` networks trained together (one
``vmap``), differing by initialisation and minibatch order. The prediction is the members'
mean plus ``spread_weight`` times their standard deviation: members agree where data are dense
and disagree where the network would extrapolate, so a positive weight keeps the search away
from profiles whose cost is only optimistically guessed (the same role as the forest's
``spread_weight``).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import NamedTuple

import numpy as np
from tqdm.auto import tqdm

from jaxmpc._lazy import jax, jit, jnp, optax, pytree_dataclass, static_field
from jaxmpc._checks import (
    NON_NEGATIVE,
    POSITIVE,
    SEED,
    at_least,
    check_settings,
    described,
    finite_array,
    interval,
    one_of,
    positive_int,
    setting,
)
from jaxmpc.surrogates.base import Fitted, SurrogateKind, check_arrays, register_surrogate
from jaxmpc.learning_set import validation_blocks

#: The hidden layers' activations by name (``jax.nn``'s, which ``flax.linen`` re-exports).
ACTIVATIONS = {"swish": lambda x: jax.nn.swish(x), "tanh": lambda x: jnp.tanh(x),
               "softplus": lambda x: jax.nn.softplus(x), "gelu": lambda x: jax.nn.gelu(x)}


@functools.cache
def _network_class():
    """The flax module of one member, declared at its first use (flax is not imported with
    this module, so that a config names a surrogate without it)."""
    import flax.linen as nn

    class _Network(nn.Module):
        widths: tuple[int, ...]
        activation: str

        @nn.compact
        def __call__(self, x):
            act = ACTIVATIONS[self.activation]
            for width in self.widths:
                x = act(nn.Dense(width)(x))
            return nn.Dense(1)(x)[..., 0]

    return _Network


def _Network(widths: tuple[int, ...], activation: str):
    """One member's network: ``features: (..., n_features) -> (...)``."""
    return _network_class()(widths, activation)


@functools.cache
def _initial_weights(widths: tuple[int, ...], activation: str):
    """``(member_keys: (M, 2), x: (1, n_features)) -> weights`` (every leaf ``(M, ...)``): each
    member's initial weights, one compiled program per network (kept for the process).
    Eagerly, each layer's truncated-normal draw compiles a program of its own (seconds
    apiece in float64); compiled whole, the numbers are the same."""
    network = _Network(widths, activation)
    return jax.jit(jax.vmap(lambda key, x: network.init(key, x)["params"], in_axes=(0, None)))


@pytree_dataclass
class MLPParams:
    """Weights (stacked over ``n_members``) and standardisation of a fitted MLP ensemble
    (a pytree; ``widths`` and ``activation`` are static)."""

    weights: dict  # flax params, every leaf with a leading (n_members,) axis
    x_mean: jax.Array  # (n_features,)
    x_std: jax.Array  # (n_features,)
    y_mean: jax.Array  # ()
    y_std: jax.Array  # ()
    spread_weight: jax.Array  # ()
    widths: tuple[int, ...] = static_field()
    activation: str = static_field()
    # Support penalty (absent: ``support_centres is None``, the prediction is unchanged).
    support_centres: jax.Array | None = None  # (K, n_features), standardised units
    support_radius: jax.Array | None = None  # ()
    support_weight: jax.Array | None = None  # ()

    @property
    def n_features(self) -> int:
        return int(self.x_mean.shape[0])

    @property
    def n_members(self) -> int:
        return int(self.weights["Dense_0"]["kernel"].shape[0])


def mlp_predict(params: MLPParams, features):
    """Predicted cost for one regressor ``features: (n_features,)`` -> scalar (smooth):
    the ensemble mean plus ``spread_weight`` times the ensemble standard deviation."""
    if jnp.shape(features) != (params.n_features,):
        raise ValueError(f"mlp_predict: features must have shape ({params.n_features},) "
                         f"(one regressor); got {jnp.shape(features)}")
    dtype = params.weights["Dense_0"]["kernel"].dtype
    z = ((features - params.x_mean) / params.x_std).astype(dtype)
    network = _Network(params.widths, params.activation)
    members = jax.vmap(lambda w: network.apply({"params": w}, z))(params.weights)
    members = members.astype(features.dtype) * params.y_std + params.y_mean
    mean = jnp.mean(members)
    # sqrt(var + tiny) keeps the gradient finite when all members agree exactly.
    spread = jnp.sqrt(jnp.mean((members - mean) ** 2) + 1e-30)
    prediction = mean + params.spread_weight * spread
    if params.support_centres is not None:
        prediction = prediction + support_penalty(params, z.astype(features.dtype))
    return prediction


def support_penalty(params: MLPParams, z):
    """``support_weight * y_std * max(0, d - r)^2`` for a standardised regressor ``z:
    (n_features,)``, ``d`` its RMS distance to the nearest support centre."""
    squared = jnp.mean((params.support_centres.astype(z.dtype) - z) ** 2, axis=1)
    distance = jnp.sqrt(jnp.min(squared) + 1e-30)
    excess = jnp.maximum(distance - params.support_radius, 0.0)
    return params.support_weight * params.y_std * excess**2


def fit_support(z, n_centres: int, quantile: float, seed: int, max_rows: int = 20_000):
    """k-means centres ``(K, F)`` of standardised rows ``z: (R, F)`` (on at most
    ``max_rows`` of them) and the radius holding ``quantile`` of all rows."""
    from sklearn.cluster import MiniBatchKMeans

    rng = np.random.default_rng(seed)
    rows = z if z.shape[0] <= max_rows else z[rng.choice(z.shape[0], max_rows, replace=False)]
    k = min(n_centres, rows.shape[0])
    centres = MiniBatchKMeans(k, random_state=seed, n_init=3, batch_size=4096).fit(
        rows).cluster_centers_
    distance = np.empty(z.shape[0])
    for a in range(0, z.shape[0], 4096):  # nearest centre of every row, in blocks
        block = z[a:a + 4096]
        squared = ((block[:, None, :] - centres[None]) ** 2).mean(-1)
        distance[a:a + 4096] = np.sqrt(squared.min(1))
    return centres, float(np.quantile(distance, quantile))


def check_mlp_params(params: MLPParams, n_features: int) -> None:
    """Raise ``ValueError`` if ``params`` do not fit regressors of width ``n_features``."""
    first = params.weights["Dense_0"]["kernel"].shape[1]
    shapes = {"x_mean": params.x_mean.shape, "x_std": params.x_std.shape}
    if first != n_features or any(s != (n_features,) for s in shapes.values()):
        raise ValueError(
            f"MLP expects {first} features with standardisation shapes {shapes}; the regressor "
            f"has {n_features} features"
        )
    if not (np.all(np.isfinite(np.asarray(params.x_std))) and np.all(np.asarray(params.x_std) > 0)
            and float(params.y_std) > 0):
        raise ValueError("MLP standardisation must have finite, positive scales (x_std, y_std)")


#: How the early-stopping rows are held out ([`MLPTrainSettings.validation`][jaxmpc.surrogates.mlp.MLPTrainSettings.validation]).
VALIDATIONS = ("random_rows", "time_blocks", "none")


def _widths(widths, name, _) -> None:
    if len(widths) == 0:
        raise ValueError(f"{name} must not be empty; got {widths!r}")
    for w in widths:
        positive_int(w, f"{name}[i]")


def _dtype(value, name, _):
    if value not in ("float32", "float64"):
        raise ValueError(f"{name} must be float32 or float64; got {value!r}")


@dataclasses.dataclass(frozen=True)
class MLPTrainSettings:
    """Training settings of the MLP ensemble (``[surrogate.mlp]``, static).

    Attributes:
        widths: hidden layer widths.
        activation: hidden activation (``swish``, ``relu``, ``tanh``, ``gelu``).
        learning_rate: Adam's peak learning rate (cosine schedule).
        batch_size: rows per step.
        max_epochs: epoch budget of a fresh fit.
        patience: epochs without a better validation loss before early stopping.
        validation_fraction: share of the training rows held out for early stopping.
        validation: how they are held out: ``"random_rows"`` (drawn at random: rows next to
            training rows, which overlapping windows make near-duplicates, so the
            validation loss reads low), ``"time_blocks"`` (a contiguous block of the
            record, with the learning split's gap of ``3 N`` samples to every training row;
            [`jaxmpc.learning_set.validation_blocks`][jaxmpc.learning_set.validation_blocks]) or ``"none"`` (no early stopping:
            every row trains for ``max_epochs`` and the last weights are kept, as a fit on
            every row that reuses a scored fit's epochs does).
        weight_decay: AdamW's decoupled weight decay.
        n_members: networks in the deep ensemble.
        spread_weight: predict ``mean + spread_weight * std`` over the members (pessimism
            where they disagree).
        dtype: parameter dtype, ``float32`` or ``float64``.
        seed: seeds the initialisation, the batches and the bootstrap.
        bootstrap: train each member on a bootstrap resample of the rows.
        support_weight: weight of the distance-to-data penalty added to the prediction
            (0: off).
        support_centres: KMeans centres that summarise the training features for that
            penalty.
        support_quantile: the quantile of training distances under which no penalty applies.
        refit_learning_rate: peak learning rate of a warm-started refit ([`refit_mlp`][jaxmpc.surrogates.mlp.refit_mlp],
            ``[iterate] warm_start``), which continues from fitted weights and so needs
            smaller steps.
        refit_epochs: epoch budget of a warm-started refit.
    """

    widths: tuple[int, ...] = setting((64, 64), described("each >= 1", _widths))
    activation: str = setting("swish", one_of(ACTIVATIONS, "one of `ACTIVATIONS`"))
    learning_rate: float = setting(3e-3, POSITIVE)
    batch_size: int = setting(256, at_least(1))
    max_epochs: int = setting(300, at_least(1))
    patience: int = setting(25, at_least(1))
    validation_fraction: float = setting(0.15, interval(0, 1, "()"))
    validation: str = setting("random_rows", one_of(VALIDATIONS, "one of these"))
    weight_decay: float = setting(1e-5, NON_NEGATIVE)
    n_members: int = setting(5, at_least(1))
    spread_weight: float = setting(0.0, NON_NEGATIVE)
    dtype: str = setting("float32", described("float32 or float64", _dtype))
    seed: int = setting(0, SEED)
    bootstrap: bool = False
    support_weight: float = setting(0.0, NON_NEGATIVE)
    support_centres: int = setting(256, at_least(1))
    support_quantile: float = setting(0.99, interval(0, 1, "(]"))
    refit_learning_rate: float = setting(1e-3, POSITIVE)
    refit_epochs: int = setting(50, at_least(1))

    def __post_init__(self):
        check_settings(self)


class MLPFit(NamedTuple):
    params: MLPParams
    history: list  # validation MSE (standardised units, mean over members) per epoch
    best_epoch: int
    train_s: float


class _MemberState(NamedTuple):
    """One member's training state on its device, between epochs."""

    weights: dict
    opt_state: optax.OptState
    best_weights: dict
    best_val: jax.Array
    rows: jax.Array  # its training rows (all of them, or its bootstrap resample)


def member_devices(n_members: int, devices=None) -> tuple:
    """The device each of an ensemble's ``n_members`` members trains on: dealt round-robin to
    ``devices`` (``None``: every device of the default backend). A small network's training
    step runs on about one thread: with one CPU device per core
    ([`jaxmpc.closed_loop.use_cpu_cores`][jaxmpc.closed_loop.use_cpu_cores]) the members train side by side, 1.5x faster on
    2 cores (``benchmarks/seed.py``). Every member runs the same one-member program, whichever
    device it is on and however many members share that device, so the fit is the one-device
    fit to the last bit (``tests/test_mlp.py``)."""
    devices = list(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must name at least one device; got an empty list")
    return tuple(devices[m % len(devices)] for m in range(n_members))


#: Validation rows are scored in chunks of this many, as many chunks as hold rows: padding
#: costs no arithmetic.
VALIDATION_CHUNK = 1024


def padded_rows(n_rows: int) -> int:
    """The rows an epoch program is compiled for: ``n_rows`` rounded up to a power of four
    (at least [`VALIDATION_CHUNK`][jaxmpc.surrogates.mlp.VALIDATION_CHUNK]). A data seed's refits train on learning sets that
    grow every round; padded to these sizes they share one compiled epoch program (the rows
    past ``n_rows`` are never drawn into a batch nor scored, so padding costs memory, not
    arithmetic), where each size compiled one of its own."""
    size = VALIDATION_CHUNK
    while size < n_rows:
        size *= 4
    return size


def _warmup_cosine(count, peak, warmup_steps, decay_steps, end_value):
    """optax's ``warmup_cosine_decay_schedule(0, peak, warmup_steps, decay_steps,
    end_value)`` with traced step counts, so one compiled epoch program serves every number
    of rows (optax's own checks its arguments in Python)."""
    count = count.astype(peak.dtype)
    warmup = peak * jnp.clip(count, 0, warmup_steps) / warmup_steps
    since = jnp.clip(count - warmup_steps, 0, decay_steps - warmup_steps)
    alpha = end_value / peak
    cosine = 0.5 * (1 + jnp.cos(jnp.pi * since / (decay_steps - warmup_steps)))
    return jnp.where(count < warmup_steps, warmup, peak * ((1 - alpha) * cosine + alpha))


def _optimiser(hyper):
    """AdamW on the warm-up + cosine schedule of ``hyper = (peak, warmup_steps,
    decay_steps, end_value, weight_decay)``; its state has the same structure whatever
    ``hyper`` holds, so the state built outside the program is the one updated inside."""
    peak, warmup_steps, decay_steps, end_value, weight_decay = hyper
    return optax.adamw(lambda count: _warmup_cosine(count, peak, warmup_steps, decay_steps,
                                                    end_value), weight_decay=weight_decay)


@jit(static_argnames=("widths", "activation", "batch_size"))
def _member_epoch(w, opt_state, best_w, best_val, order, rows, n_train, rows_data, n_val,
                  hyper, *, widths, activation, batch_size):
    """One member's epoch: ``n_train // batch_size`` minibatch steps through the training
    rows in the random ``order`` (its first ``n_train`` positions), then the validation loss
    on the first ``n_val`` validation rows (each member keeps its best-validation weights;
    ``n_val = 0``: no validation, the last weights are kept).

    Every member of every fit of a data seed runs this one program on its own device, so its
    numbers do not depend on how many devices there are or how many members share one (a
    loop or vmap over the members would compile differently for each count), nor on the
    padding: padded rows are never drawn, and padded validation rows are never scored. The
    data, the row counts and the schedule are arguments, not constants of the program."""
    network = _Network(widths, activation)
    optimiser = _optimiser(hyper)
    x_train, y_train, x_val, y_val = rows_data

    def loss_fn(w, x, y):
        return jnp.mean((network.apply({"params": w}, x) - y) ** 2)

    def step(i, carry):
        w, opt_state, loss_sum = carry
        idx = rows[jax.lax.dynamic_slice_in_dim(order, i * batch_size, batch_size)]
        loss, grads = jax.value_and_grad(loss_fn)(w, x_train[idx], y_train[idx])
        updates, opt_state = optimiser.update(grads, opt_state, w)
        return optax.apply_updates(w, updates), opt_state, loss_sum + loss

    n_steps = n_train // batch_size
    w, opt_state, loss_sum = jax.lax.fori_loop(0, n_steps, step,
                                               (w, opt_state, jnp.zeros((), x_train.dtype)))
    train_loss = loss_sum / n_steps

    def score(c, total):  # the squared errors of one chunk of validation rows
        start = c * VALIDATION_CHUNK
        x = jax.lax.dynamic_slice_in_dim(x_val, start, VALIDATION_CHUNK)
        y = jax.lax.dynamic_slice_in_dim(y_val, start, VALIDATION_CHUNK)
        error = network.apply({"params": w}, x) - y
        held = start + jnp.arange(VALIDATION_CHUNK) < n_val
        return total + jnp.sum(jnp.where(held, error, 0.0) ** 2)

    n_chunks = (n_val + VALIDATION_CHUNK - 1) // VALIDATION_CHUNK
    squared = jax.lax.fori_loop(0, n_chunks, score, jnp.zeros((), x_val.dtype))
    validates = n_val > 0
    val_loss = jnp.where(validates, squared / jnp.maximum(n_val, 1), train_loss)
    # Each member keeps its best-validation weights; without validation, the last ones.
    better = jnp.logical_or(val_loss < best_val, jnp.logical_not(validates))
    best_w = jax.tree_util.tree_map(lambda new, old: jnp.where(better, new, old), w, best_w)
    return w, opt_state, best_w, jnp.minimum(best_val, val_loss), train_loss, val_loss


def _padded(array: np.ndarray, n_rows: int) -> np.ndarray:
    """``array`` with zero rows appended up to ``n_rows``."""
    return np.pad(array, [(0, n_rows - array.shape[0])] + [(0, 0)] * (array.ndim - 1))


def fit_mlp(features, labels, settings: MLPTrainSettings = MLPTrainSettings(),
            progress: bool = True, init: MLPParams | None = None, devices=None,
            decision_index=None, gap: int = 0) -> MLPFit:
    """Fit the MLP ensemble with AdamW, a warm-up + cosine learning-rate schedule, minibatches
    and early stopping on a validation split (each member keeps its best-validation weights;
    training stops when the members' mean validation loss has not improved for ``patience``
    epochs). Training runs in ``settings.dtype`` (float32 by default: 2-3x faster on CPU).

    Args:
        features: ``(n, n_features)``; labels: ``(n,)``.
        init: start from these fitted parameters (their weights *and* their standardisation,
            which the weights are tied to) instead of a fresh initialisation; ``settings``
            must have their widths, activation and number of members. ``None``: a fresh fit.
        devices: the devices the members are trained on, side by side
            ([`member_devices`][jaxmpc.surrogates.mlp.member_devices]); ``None``: every device of the default backend.
        decision_index: ``(n,)`` the rows' decision indices in record order, and ``gap``
            the samples kept between validation and training rows (``validation =
            "time_blocks"``).

    Raises:
        ValueError: non-finite features or labels, mismatched rows, too few rows, an ``init``
            that does not match ``settings`` or the features, or a non-finite training loss
            (divergence is reported, never returned as NaN weights).
    """
    features = finite_array(features, "features", ndim=2)
    labels = finite_array(labels, "labels", ndim=1)
    if labels.shape[0] != features.shape[0]:
        raise ValueError(f"features and labels must have the same number of rows; got "
                         f"{features.shape[0]} and {labels.shape[0]}")
    s = settings
    rng = np.random.default_rng(s.seed)
    validates = s.validation != "none"
    if s.validation == "random_rows":
        order = rng.permutation(features.shape[0])
        n_val = max(1, int(round(s.validation_fraction * features.shape[0])))
        val_idx, train_idx = order[:n_val], order[n_val:]
    elif s.validation == "time_blocks":
        if decision_index is None or np.shape(decision_index) != (features.shape[0],):
            raise ValueError("validation = 'time_blocks' needs decision_index: the rows' "
                             "decision indices, one per row")
        train_idx, val_idx = validation_blocks(decision_index, gap, s.validation_fraction,
                                               s.seed)
    else:
        train_idx, val_idx = np.arange(features.shape[0]), np.arange(0)
    if train_idx.size < s.batch_size:
        raise ValueError(f"need at least batch_size + validation rows ({s.batch_size} + "
                         f"{val_idx.size}); got {train_idx.size} training rows of "
                         f"{features.shape[0]}")

    if init is None:
        x_mean = features[train_idx].mean(0)
        x_std = features[train_idx].std(0)
        x_std = np.where(x_std > 0, x_std, 1.0)  # a constant feature carries no information
        y_mean, y_std = labels[train_idx].mean(), labels[train_idx].std()
        y_std = y_std if y_std > 0 else 1.0
    else:
        check_init(init, s, features.shape[1])
        # The weights were trained on these standardised units: keep them.
        x_mean, x_std = np.asarray(init.x_mean), np.asarray(init.x_std)
        y_mean, y_std = float(init.y_mean), float(init.y_std)
    if not np.all(np.isfinite([*x_mean, *x_std, y_mean, y_std])):
        raise ValueError("feature or label standardisation is not finite (values too large "
                         "to standardise); rescale the cost or the data")
    dtype = jnp.dtype(s.dtype) if jax.config.jax_enable_x64 else jnp.float32
    # Standardised, split and padded on the host, then put on each device once: on the
    # device, each of these steps would compile a small program for each fit's shapes.
    xs = np.asarray((features - x_mean) / x_std).astype(dtype)
    ys = np.asarray((labels - y_mean) / y_std).astype(dtype)
    x_train, y_train, x_val, y_val = xs[train_idx], ys[train_idx], xs[val_idx], ys[val_idx]

    member_keys = jax.random.split(jax.random.PRNGKey(s.seed), s.n_members)
    weights = (_initial_weights(tuple(s.widths), s.activation)(member_keys, x_train[:1])
               if init is None else init.weights)
    weights = jax.tree_util.tree_map(lambda a: a.astype(dtype), weights)
    devices_of = member_devices(s.n_members, devices)
    steps_per_epoch = x_train.shape[0] // s.batch_size
    hyper = tuple(jnp.asarray(v, dtype) for v in (
        s.learning_rate, steps_per_epoch, steps_per_epoch * s.max_epochs,
        s.learning_rate * 1e-2, s.weight_decay))
    optimiser = _optimiser(hyper)

    # Each member's training rows: all of them, or (bootstrap) its own resample of them;
    # padded, with the rows and the validation rows, to the sizes of one compiled program.
    n_train, n_val = x_train.shape[0], x_val.shape[0]
    n_train_padded, n_val_padded = padded_rows(n_train), padded_rows(n_val)
    member_rows = (rng.integers(0, n_train, size=(s.n_members, n_train)) if s.bootstrap
                   else np.broadcast_to(np.arange(n_train), (s.n_members, n_train)))
    member_rows = np.pad(member_rows, [(0, 0), (0, n_train_padded - n_train)])
    rows_data = (_padded(x_train, n_train_padded), _padded(y_train, n_train_padded),
                 _padded(x_val, n_val_padded), _padded(y_val, n_val_padded))
    program = functools.partial(_member_epoch, widths=tuple(s.widths),
                                activation=s.activation, batch_size=s.batch_size)

    # Each member's state lives on its device; the data once on every device used.
    data_on = {d: jax.device_put(rows_data, d) for d in set(devices_of)}

    def member_state(m, device):
        w = jax.device_put(jax.tree_util.tree_map(lambda a: a[m], weights), device)
        return _MemberState(w, jax.device_put(optimiser.init(w), device), w,
                            jax.device_put(jnp.asarray(jnp.inf, dtype), device),
                            jax.device_put(jnp.asarray(member_rows[m], jnp.int32), device))

    states = [member_state(m, d) for m, d in enumerate(devices_of)]
    hyper_on = {d: jax.device_put(hyper, d) for d in set(devices_of)}

    start = time.perf_counter()
    # The minibatch order of each member and epoch, drawn on the host from the fit's seed:
    # the same orders whatever the padding and whichever device a member trains on.
    orders = np.random.default_rng([s.seed, 1])
    best_mean, best_epoch, history = np.inf, 0, []
    bar = tqdm(range(s.max_epochs), desc="fit mlp", disable=not progress, mininterval=1.0)
    for i in bar:
        losses = []
        for m, d in enumerate(devices_of):  # dispatched without waiting: side by side
            order = _padded(orders.permutation(n_train).astype(np.int32), n_train_padded)
            state = states[m]
            *trained, train_loss, val_loss = program(
                state.weights, state.opt_state, state.best_weights, state.best_val,
                jax.device_put(order, d), state.rows, np.int32(n_train), data_on[d],
                np.int32(n_val), hyper_on[d])
            states[m] = _MemberState(*trained, state.rows)
            losses.append((train_loss, val_loss))
        train_loss = np.array([float(t) for t, _ in losses])
        val_loss = np.array([float(v) for _, v in losses])
        if not (np.all(np.isfinite(train_loss)) and np.all(np.isfinite(val_loss))):
            raise ValueError(f"MLP training loss is not finite at epoch {i} (train "
                             f"{train_loss.tolist()}, validation {val_loss.tolist()}); lower "
                             f"learning_rate")
        history.append(float(val_loss.mean()))
        if history[-1] < best_mean:
            best_mean, best_epoch = history[-1], i
        bar.set_postfix(val=f"{history[-1]:.2e}", best=f"{best_mean:.2e}")
        if validates and i - best_epoch >= s.patience:
            break
    bar.close()
    # Stacked on one device, as the controller uses them: what it computes with them does
    # not depend on how the fit was dealt.
    home = jax.devices()[0]
    best_weights = jax.tree_util.tree_map(
        lambda *leaves: jnp.stack([jax.device_put(a, home) for a in leaves]),
        *[state.best_weights for state in states])
    stats_dtype = jnp.asarray(0.0).dtype
    params = MLPParams(best_weights, jnp.asarray(x_mean, stats_dtype),
                       jnp.asarray(x_std, stats_dtype), jnp.asarray(y_mean, stats_dtype),
                       jnp.asarray(y_std, stats_dtype), jnp.asarray(s.spread_weight, stats_dtype),
                       tuple(s.widths), s.activation)
    if s.support_weight > 0:
        centres, radius = fit_support(np.asarray((features[train_idx] - x_mean) / x_std),
                                      s.support_centres, s.support_quantile, s.seed)
        params = params.replace(support_centres=jnp.asarray(centres, stats_dtype),
                                support_radius=jnp.asarray(radius, stats_dtype),
                                support_weight=jnp.asarray(s.support_weight, stats_dtype))
    return MLPFit(params, history, best_epoch, time.perf_counter() - start)


def check_init(init, settings: MLPTrainSettings, n_features: int) -> None:
    """Raise ``ValueError`` unless ``init`` is MLP parameters that ``settings`` can continue
    training: the same widths, activation and members, for ``n_features`` features."""
    if not isinstance(init, MLPParams):
        raise ValueError(f"init must be MLPParams; got {type(init).__name__}")
    check_mlp_params(init, n_features)
    if tuple(init.widths) != tuple(settings.widths) or init.activation != settings.activation:
        raise ValueError(f"init has widths {list(init.widths)} and activation "
                         f"{init.activation!r}; the settings have {list(settings.widths)} and "
                         f"{settings.activation!r}")
    if init.n_members != settings.n_members:
        raise ValueError(f"init has {init.n_members} members; the settings have "
                         f"n_members = {settings.n_members}")


def refit_mlp(params: MLPParams, features, labels,
              settings: MLPTrainSettings = MLPTrainSettings(), progress: bool = True,
              decision_index=None, gap: int = 0) -> MLPFit:
    """Continue training ``params`` on ``features: (n, n_features)``, ``labels: (n,)`` (for
    iterative learning: the old rows plus new closed-loop ones): [`fit_mlp`][jaxmpc.surrogates.mlp.fit_mlp] from
    ``params``, with ``settings.refit_learning_rate`` and ``settings.refit_epochs``. A fresh
    initialisation moves the fit more than a few thousand new rows do; continuing from the
    fitted weights lets the new rows, not the initialisation, decide what changes."""
    continued = dataclasses.replace(settings, learning_rate=settings.refit_learning_rate,
                                    max_epochs=settings.refit_epochs)
    return fit_mlp(features, labels, continued, progress=progress, init=params,
                   decision_index=decision_index, gap=gap)


def _checked(fit: MLPFit, features) -> Fitted:
    check_mlp_params(fit.params, np.shape(features)[1])
    return Fitted(fit.params, None)


def _fit(features, labels, settings: MLPTrainSettings, progress: bool = False,
         decision_index=None, gap: int = 0) -> Fitted:
    fit = fit_mlp(features, labels, settings, progress=progress,
                  decision_index=decision_index, gap=gap)
    # The epochs the held-out rows chose: a fit on every row trains as long.
    return _checked(fit, features)._replace(choices={"max_epochs": fit.best_epoch + 1})


def _refit(params, features, labels, settings: MLPTrainSettings,
           progress: bool = False, decision_index=None, gap: int = 0) -> Fitted:
    fit = refit_mlp(params, features, labels, settings, progress=progress,
                    decision_index=decision_index, gap=gap)
    return _checked(fit, features)._replace(choices={"refit_epochs": fit.best_epoch + 1})


def _deploy_settings(settings: MLPTrainSettings, choices: dict) -> MLPTrainSettings:
    """A fit on every row: no validation rows, for the epochs the scored fit chose."""
    return dataclasses.replace(settings, validation="none", **choices)


_STATS = ("x_mean", "x_std", "y_mean", "y_std", "spread_weight")
_SUPPORT = ("support_centres", "support_radius", "support_weight")


def _to_arrays(params: MLPParams):
    arrays = {f: np.asarray(getattr(params, f)) for f in _STATS}
    if params.support_centres is not None:
        arrays.update({f: np.asarray(getattr(params, f)) for f in _SUPPORT})
    for layer, leaves in params.weights.items():
        for leaf, value in leaves.items():
            arrays[f"weights/{layer}/{leaf}"] = np.asarray(value)
    return arrays, {"widths": list(params.widths), "activation": params.activation}


def _from_arrays(arrays, static) -> MLPParams:
    check_arrays(arrays, _STATS, "mlp")
    if not isinstance(static, dict):
        raise ValueError(f"mlp: static settings must be a table; got {static!r}")
    widths, activation = static.get("widths"), static.get("activation")
    if not (isinstance(widths, list) and widths
            and all(isinstance(w, int) and not isinstance(w, bool) and w > 0 for w in widths)):
        raise ValueError(f"mlp: widths must be a non-empty list of positive integers; "
                         f"got {widths!r}")
    if activation not in ACTIVATIONS:
        raise ValueError(f"mlp: activation must be one of {sorted(ACTIVATIONS)}; "
                         f"got {activation!r}")
    weights: dict = {}
    for name, value in arrays.items():
        if name.startswith("weights/"):
            parts = name.split("/")
            if len(parts) != 3:
                raise ValueError(f"mlp: bad weight array name {name!r}")
            weights.setdefault(parts[1], {})[parts[2]] = jnp.asarray(value)
    expected = {f"Dense_{i}" for i in range(len(widths) + 1)}
    if set(weights) != expected or any(set(v) != {"kernel", "bias"} for v in weights.values()):
        raise ValueError(f"mlp: weight arrays {sorted(weights)} do not match widths {widths}")
    # Each layer's kernel (members, in, out) and bias (members, out) chain into the next
    # (a mismatch would fail inside jit, or broadcast silently).
    first = weights["Dense_0"]["kernel"]
    n_members, width_in = (first.shape[0], first.shape[1]) if first.ndim == 3 else (0, 0)
    for i, width_out in enumerate(list(widths) + [1]):
        kernel, bias = weights[f"Dense_{i}"]["kernel"], weights[f"Dense_{i}"]["bias"]
        if kernel.shape != (n_members, width_in, width_out) or \
                bias.shape != (n_members, width_out):
            raise ValueError(f"mlp: layer Dense_{i} has kernel {kernel.shape} and bias "
                             f"{bias.shape}; widths {widths} and {n_members} members need "
                             f"({n_members}, {width_in}, {width_out}) and "
                             f"({n_members}, {width_out})")
        width_in = width_out
    params = MLPParams(weights, *(jnp.asarray(arrays[f]) for f in _STATS), tuple(widths),
                       activation)
    present = [f for f in _SUPPORT if f in arrays]
    if present:
        check_arrays(arrays, _SUPPORT, "mlp support")
        centres = np.asarray(arrays["support_centres"])
        if centres.ndim != 2 or centres.shape[1] != params.n_features:
            raise ValueError(f"mlp: support_centres must be (K, {params.n_features}); got "
                             f"{centres.shape}")
        params = params.replace(**{f: jnp.asarray(arrays[f]) for f in _SUPPORT})
    check_mlp_params(params, params.n_features)
    return params


def _mean_params(params: MLPParams) -> MLPParams:
    """The plain ensemble mean: no spread and no support penalty."""
    params = params.replace(spread_weight=jnp.zeros_like(params.spread_weight))
    if params.support_centres is not None:
        params = params.replace(support_weight=jnp.zeros_like(params.support_weight))
    return params


def numpy_predict(params, host_model=None):
    """The MLP ensemble ``params`` as a NumPy function of one feature row ``(n_features,)``
    (the speed benchmarks' host baseline): the members' mean plus ``spread_weight`` times
    their standard deviation, as [`mlp_predict`][jaxmpc.surrogates.mlp.mlp_predict] computes it. ``host_model`` is unused."""
    activations = {"swish": lambda x: x / (1.0 + np.exp(-x)), "tanh": np.tanh,
                   "softplus": lambda x: np.logaddexp(x, 0.0),
                   "gelu": lambda x: 0.5 * x * (1 + np.tanh(0.7978845608 * (x + 0.044715 * x**3)))}
    act = activations[params.activation]
    layers = [(np.asarray(params.weights[f"Dense_{i}"]["kernel"]),
               np.asarray(params.weights[f"Dense_{i}"]["bias"]))
              for i in range(len(params.widths) + 1)]
    x_mean, x_std = np.asarray(params.x_mean), np.asarray(params.x_std)
    y_mean, y_std = float(params.y_mean), float(params.y_std)
    spread_weight = float(params.spread_weight)
    dtype = layers[0][0].dtype

    def evaluate(row):
        h = np.broadcast_to(((row - x_mean) / x_std).astype(dtype),
                            (layers[0][0].shape[0], x_mean.shape[0]))
        for i, (kernel, bias) in enumerate(layers):
            h = np.einsum("mi,mio->mo", h, kernel) + bias
            if i < len(layers) - 1:
                h = act(h)
        members = h[:, 0].astype(float) * y_std + y_mean
        return float(members.mean() + spread_weight * members.std())
    return evaluate


MLP = register_surrogate(SurrogateKind(
    name="mlp", settings=MLPTrainSettings, params_type=MLPParams, fit=_fit,
    predict=mlp_predict, to_arrays=_to_arrays, from_arrays=_from_arrays,
    mean_params=_mean_params, differentiable=True, refit=_refit, time_aware=True,
    deploy_settings=_deploy_settings,
    smoke_settings={"max_epochs": 2, "n_members": 2}, host_predict=numpy_predict))
