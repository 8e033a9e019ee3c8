"""Smooth MLP cost surrogate (flax + optax), behind the same ``predict(params, features)``.

A forest is piecewise constant, so only a derivative-free search can use it. An MLP with a
smooth activation gives a differentiable cost of the regressor, hence of the knot values, so a
wide multi-start search can be polished with gradients (:mod:`jaxmpc.optimisers.gradient`).

Inputs and labels are standardised with statistics of the training rows; the statistics live
in :class:`MLPParams` with the network weights, so prediction needs nothing else.
"""

from __future__ import annotations

import dataclasses
import time
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from jaxmpc._checks import finite_array, positive_int

ACTIVATIONS = {"swish": nn.swish, "tanh": jnp.tanh, "softplus": nn.softplus, "gelu": nn.gelu}


class _Network(nn.Module):
    widths: tuple[int, ...]
    activation: str

    @nn.compact
    def __call__(self, x):
        act = ACTIVATIONS[self.activation]
        for width in self.widths:
            x = act(nn.Dense(width)(x))
        return nn.Dense(1)(x)[..., 0]


class MLPParams(NamedTuple):
    """Weights and standardisation of a fitted MLP (a pytree; ``widths``/``activation`` static)."""

    weights: dict
    x_mean: jax.Array  # (n_features,)
    x_std: jax.Array  # (n_features,)
    y_mean: jax.Array  # ()
    y_std: jax.Array  # ()
    widths: tuple[int, ...]
    activation: str

    @property
    def n_features(self) -> int:
        return int(self.x_mean.shape[0])


jax.tree_util.register_pytree_node(
    MLPParams,
    lambda p: (tuple(p[:5]), (p.widths, p.activation)),
    lambda aux, leaves: MLPParams(*leaves, *aux),
)


def mlp_predict(params: MLPParams, features):
    """Predicted cost for one regressor ``features: (n_features,)`` -> scalar (smooth)."""
    z = (features - params.x_mean) / params.x_std
    out = _Network(params.widths, params.activation).apply({"params": params.weights}, z)
    return out * params.y_std + params.y_mean


def check_mlp_params(params: MLPParams, n_features: int) -> None:
    """Raise ``ValueError`` if ``params`` do not fit regressors of width ``n_features``."""
    first = params.weights["Dense_0"]["kernel"].shape[0]
    shapes = {"x_mean": params.x_mean.shape, "x_std": params.x_std.shape}
    if first != n_features or any(s != (n_features,) for s in shapes.values()):
        raise ValueError(
            f"MLP expects {first} features with standardisation shapes {shapes}; the regressor "
            f"has {n_features} features"
        )
    if not (np.all(np.isfinite(np.asarray(params.x_std))) and np.all(np.asarray(params.x_std) > 0)
            and float(params.y_std) > 0):
        raise ValueError("MLP standardisation must have finite, positive scales (x_std, y_std)")


@dataclasses.dataclass(frozen=True)
class MLPTrainSettings:
    """Training settings (static). ``validation_fraction`` of the training rows is held out
    for early stopping with ``patience`` epochs."""

    widths: tuple[int, ...] = (64, 64)
    activation: str = "swish"
    learning_rate: float = 3e-3
    batch_size: int = 256
    max_epochs: int = 300
    patience: int = 25
    validation_fraction: float = 0.15
    weight_decay: float = 1e-5
    seed: int = 0

    def __post_init__(self):
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}; "
                             f"got {self.activation!r}")
        if len(self.widths) == 0:
            raise ValueError(f"widths must not be empty; got {self.widths!r}")
        for w in self.widths:
            positive_int(w, "widths[i]")
        positive_int(self.batch_size, "batch_size")
        positive_int(self.max_epochs, "max_epochs")
        positive_int(self.patience, "patience")
        if not 0.0 < self.validation_fraction < 1.0:
            raise ValueError(f"validation_fraction must be in (0, 1); "
                             f"got {self.validation_fraction!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be > 0; got {self.learning_rate!r}")


class MLPFit(NamedTuple):
    params: MLPParams
    history: list  # validation MSE (standardised units) per epoch
    best_epoch: int
    train_s: float


def fit_mlp(features, labels, settings: MLPTrainSettings = MLPTrainSettings(),
            progress: bool = True) -> MLPFit:
    """Fit the MLP with Adam(W), a warm-up + cosine learning-rate schedule, minibatches and
    early stopping on a validation split; returns the best-validation weights.

    Raises:
        ValueError: non-finite features or labels, mismatched rows, too few rows, or a
            non-finite training loss (divergence is reported, never returned as NaN weights).
    """
    features = finite_array(features, "features", ndim=2)
    labels = finite_array(labels, "labels", ndim=1)
    if labels.shape[0] != features.shape[0]:
        raise ValueError(f"features and labels must have the same number of rows; got "
                         f"{features.shape[0]} and {labels.shape[0]}")
    s = settings
    rng = np.random.default_rng(s.seed)
    order = rng.permutation(features.shape[0])
    n_val = max(1, int(round(s.validation_fraction * features.shape[0])))
    if features.shape[0] - n_val < s.batch_size:
        raise ValueError(f"need at least batch_size + validation rows ({s.batch_size} + {n_val});"
                         f" got {features.shape[0]} rows")
    val_idx, train_idx = order[:n_val], order[n_val:]

    x_mean = features[train_idx].mean(0)
    x_std = features[train_idx].std(0)
    x_std = np.where(x_std > 0, x_std, 1.0)  # a constant feature carries no information
    y_mean, y_std = labels[train_idx].mean(), labels[train_idx].std()
    y_std = y_std if y_std > 0 else 1.0
    dtype = jnp.asarray(0.0).dtype
    xs = jnp.asarray((features - x_mean) / x_std, dtype)
    ys = jnp.asarray((labels - y_mean) / y_std, dtype)
    x_train, y_train, x_val, y_val = xs[train_idx], ys[train_idx], xs[val_idx], ys[val_idx]

    network = _Network(tuple(s.widths), s.activation)
    weights = network.init(jax.random.PRNGKey(s.seed), x_train[:1])["params"]
    steps_per_epoch = x_train.shape[0] // s.batch_size
    schedule = optax.warmup_cosine_decay_schedule(
        0.0, s.learning_rate, warmup_steps=steps_per_epoch,
        decay_steps=steps_per_epoch * s.max_epochs, end_value=s.learning_rate * 1e-2)
    optimiser = optax.adamw(schedule, weight_decay=s.weight_decay)
    opt_state = optimiser.init(weights)

    def loss_fn(w, x, y):
        return jnp.mean((network.apply({"params": w}, x) - y) ** 2)

    @jax.jit
    def epoch(w, opt_state, key):
        perm = jax.random.permutation(key, x_train.shape[0])[: steps_per_epoch * s.batch_size]
        batches = perm.reshape(steps_per_epoch, s.batch_size)

        def step(carry, idx):
            w, opt_state = carry
            loss, grads = jax.value_and_grad(loss_fn)(w, x_train[idx], y_train[idx])
            updates, opt_state = optimiser.update(grads, opt_state, w)
            return (optax.apply_updates(w, updates), opt_state), loss

        (w, opt_state), losses = jax.lax.scan(step, (w, opt_state), batches)
        return w, opt_state, jnp.mean(losses), loss_fn(w, x_val, y_val)

    start = time.perf_counter()
    key = jax.random.PRNGKey(s.seed + 1)
    best_val, best_weights, best_epoch, history = np.inf, weights, 0, []
    bar = tqdm(range(s.max_epochs), desc="fit mlp", disable=not progress)
    for i in bar:
        key, sub = jax.random.split(key)
        weights, opt_state, train_loss, val_loss = epoch(weights, opt_state, sub)
        train_loss, val_loss = float(train_loss), float(val_loss)
        if not (np.isfinite(train_loss) and np.isfinite(val_loss)):
            raise ValueError(f"MLP training loss is not finite at epoch {i} (train {train_loss},"
                             f" validation {val_loss}); lower learning_rate")
        history.append(val_loss)
        if val_loss < best_val:
            best_val, best_weights, best_epoch = val_loss, weights, i
        bar.set_postfix(val=f"{val_loss:.2e}", best=f"{best_val:.2e}")
        if i - best_epoch >= s.patience:
            break
    bar.close()
    params = MLPParams(best_weights, jnp.asarray(x_mean, dtype), jnp.asarray(x_std, dtype),
                       jnp.asarray(y_mean, dtype), jnp.asarray(y_std, dtype),
                       tuple(s.widths), s.activation)
    return MLPFit(params, history, best_epoch, time.perf_counter() - start)
