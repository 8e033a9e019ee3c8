"""Learned-dynamics MPC: an ensemble NARX model of the plant, planned by any search.

The model-based reinforcement-learning route (PETS, Chua et al. 2018; MPPI, Williams et al.
2017) that a control engineer with plant data and no model would reach for beside cost
identification. Only ``y`` is measured, so the model is a NARX map

    y[k+1] - y[k] = f(y[k-p+1..k], u[k-q+1..k])

fitted with the library's MLP ensemble (`jaxmpc.surrogates.fit_mlp`, one ensemble per
output channel, the members' mean as the prediction):

* ``loss = "one_step"``: on one-step differences only;
* ``loss = "multi_step"``: then fine-tuned on the simulation error over ``rollout`` steps
  (the model rolled out on its own predictions from each training row, under the recorded
  inputs): the known remedy for rollouts that run away when only one step was ever fitted.

A plan is scored on one of two propagations of the ensemble:

* ``propagation = "mean"``: one rollout on the members' mean at every step;
* ``propagation = "members"``: PETS' trajectory sampling with one particle per member (TS-inf:
  each particle keeps its member for the whole horizon), the plan's cost the mean of the
  members' rollout costs. The members' disagreement then shapes the cost as it grows along
  the horizon, instead of being averaged away at each step; the arithmetic is the same.

A decision rolls the model out over the horizon under each candidate plan (the same
[`InputProfile`][jaxmpc.parameterisation.InputProfile]), scores the rollout with the same cost and
searches with the controller's [`Search`][jaxmpc.optimisers.search.Search] inside the same box
([`ProfilePlanner`][jaxmpc.planner.ProfilePlanner]). The rollout is differentiable, so the gradient
searches serve as well as ``Search("mppi")``. One cost evaluation is one rollout.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import POSITIVE, at_least, check_settings, one_of, positive_int, setting
from jaxmpc.costs import Cost, check_cost
from jaxmpc.learning_set import LearningSet
from jaxmpc.planner import PlannedController, ProfilePlanner, make_planner
from jaxmpc.surrogates.mlp import MLPParams, MLPTrainSettings, fit_mlp, mlp_predict

LOSSES = ("one_step", "multi_step")
PROPAGATIONS = ("mean", "members")


@dataclasses.dataclass(frozen=True)
class NarxSettings:
    """``[controller.learned_dynamics]``: the NARX model and how it is fitted.

    Attributes:
        y_lags: past outputs in the regressor (``y[k-p+1..k]``).
        u_lags: inputs in the regressor, the current one included.
        loss: ``"one_step"`` (differences only) or ``"multi_step"`` (then fine-tuned on the
            simulation error over ``rollout`` steps).
        rollout: steps of the multi-step loss.
        rollout_epochs: passes of the multi-step fine-tuning over the training rows.
        rollout_learning_rate: Adam's step of the fine-tuning.
        propagation: how a plan is scored: ``"mean"`` (one rollout on the members' mean) or
            ``"members"`` (one rollout per member, the mean of their costs: PETS' trajectory
            sampling, module docstring).
        mlp: the ensemble of each output channel (``[controller.learned_dynamics.mlp]``).
    """

    y_lags: int = setting(4, at_least(1))
    u_lags: int = setting(4, at_least(1))
    loss: str = setting("one_step", one_of(LOSSES, "one of these"))
    rollout: int = setting(20, at_least(2))
    rollout_epochs: int = setting(20, at_least(1))
    rollout_learning_rate: float = setting(1e-3, POSITIVE)
    propagation: str = setting("mean", one_of(PROPAGATIONS, "one of these"))
    mlp: MLPTrainSettings = MLPTrainSettings(widths=(32, 32), max_epochs=100, patience=15,
                                             n_members=4, spread_weight=0.0)

    def __post_init__(self):
        check_settings(self)
        if not isinstance(self.mlp, MLPTrainSettings):
            raise ValueError(f"mlp must be MLPTrainSettings; got {self.mlp!r}")

    @property
    def lags(self) -> int:
        return max(self.y_lags, self.u_lags)

    def width(self, n_y: int, n_u: int) -> int:
        """The regressor's width ``p n_y + q n_u``."""
        return self.y_lags * n_y + self.u_lags * n_u


def narx_learning_set(y, u, y_lags: int, u_lags: int) -> LearningSet:
    """The NARX rows of a record ``y: (T, n_y)``, ``u: (T, n_u)``: ``features: (T - L,
    y_lags n_y + u_lags n_u)`` (rows ``[y[k-p+1..k], u[k-q+1..k]]``, ``L = max(p, q)``),
    ``labels: (T - L, n_y)`` (``y[k+1] - y[k]``) and ``decision_index: (T - L,)`` (``k``)."""
    y, u = np.asarray(y, float), np.asarray(u, float)
    if y.ndim != 2 or u.ndim != 2 or y.shape[0] != u.shape[0]:
        raise ValueError(f"y and u must be (T, n_y) and (T, n_u) of one length; got "
                         f"{y.shape} and {u.shape}")
    lags = max(y_lags, u_lags)
    if y.shape[0] <= lags + 1:
        raise ValueError(f"the record must be longer than {lags + 1} samples; got {y.shape[0]}")
    ks = np.arange(lags - 1, y.shape[0] - 1)  # the current sample k of each row
    y_rows = np.concatenate([y[ks - j] for j in range(y_lags - 1, -1, -1)], axis=1)
    u_rows = np.concatenate([u[ks - j] for j in range(u_lags - 1, -1, -1)], axis=1)
    return LearningSet(np.concatenate([y_rows, u_rows], axis=1), y[ks + 1] - y[ks], ks)


def narx_step(params: tuple, y_hist, u_hist, u_k):
    """One model step: ``y[k+1]: (n_y,)`` from ``y_hist: (p, n_y)``, ``u_hist: (q - 1,
    n_u)`` and ``u_k: (n_u,)``."""
    regressor = jnp.concatenate([y_hist.reshape(-1), u_hist.reshape(-1), u_k])
    return y_hist[-1] + jnp.stack([mlp_predict(p, regressor) for p in params])


def narx_rollout(params: tuple, y_hist, u_hist, u_future):
    """The model's outputs ``y[k+1..k+N]: (N, n_y)`` under ``u_future: (N, n_u)`` (``u[k..]``)
    from ``y_hist: (p, n_y)`` (``y[k-p+1..k]``) and ``u_hist: (q - 1, n_u)``
    (``u[k-q+1..k-1]``)."""
    def step(carry, u_k):
        y_hist, u_hist = carry
        y_next = narx_step(params, y_hist, u_hist, u_k)
        u_hist = jnp.concatenate([u_hist, u_k[None]])[1:]
        return (jnp.concatenate([y_hist[1:], y_next[None]]), u_hist), y_next

    _, y_future = jax.lax.scan(step, (y_hist, u_hist), u_future)
    return y_future


def member_rollouts(params: tuple, y_hist, u_hist, u_future):
    """Each member's own rollout, ``(n_members, N, n_y)``: the rollout of
    [`narx_rollout`][jaxmpc.learned_dynamics.narx_rollout] on member ``m`` of every channel's
    ensemble alone (PETS' TS-inf trajectory sampling, one particle per member)."""
    weights = tuple(p.weights for p in params)
    counts = {p.n_members for p in params}
    if len(counts) != 1:
        raise ValueError(f"member propagation needs ensembles of one size; got {counts}")

    def one(member_weights):
        member = tuple(p.replace(weights=jax.tree_util.tree_map(lambda a: a[None], w))
                       for p, w in zip(params, member_weights))
        return narx_rollout(member, y_hist, u_hist, u_future)

    return jax.vmap(one)(weights)


def split_regressor(rows, settings: NarxSettings, n_y: int, n_u: int):
    """NARX rows ``(..., width)`` as ``(y_hist: (..., p, n_y), u_hist: (..., q - 1, n_u),
    u_k: (..., n_u))``."""
    rows = jnp.asarray(rows)
    lead = rows.shape[:-1]
    n_yh = settings.y_lags * n_y
    y_hist = rows[..., :n_yh].reshape(*lead, settings.y_lags, n_y)
    u_all = rows[..., n_yh:].reshape(*lead, settings.u_lags, n_u)
    return y_hist, u_all[..., :-1, :], u_all[..., -1, :]


def rollout_windows(rows: LearningSet, train: np.ndarray, length: int) -> np.ndarray:
    """Start rows ``(n_windows,)`` of ``length`` consecutive training rows of one record:
    ``decision_index`` goes up by one from each to the next, and every one is a training
    row."""
    k = np.asarray(rows.decision_index)
    is_train = np.zeros(k.size, bool)
    is_train[train] = True
    # run[i]: how many consecutive training rows of one record start at row i.
    run = np.zeros(k.size, int)
    for i in range(k.size - 1, -1, -1):
        if is_train[i]:
            follows = i + 1 < k.size and k[i + 1] == k[i] + 1 and is_train[i + 1]
            run[i] = run[i + 1] + 1 if follows else 1
    return np.flatnonzero(run >= length)


def multi_step_fit(params: tuple, rows: LearningSet, train: np.ndarray,
                   settings: NarxSettings, n_y: int, n_u: int, seed: int) -> tuple:
    """Fine-tune the ensembles' weights on the simulation error over ``settings.rollout``
    steps from the training rows of ``rows`` (mean squared error of the rolled-out outputs,
    each channel scaled by its one-step label spread); the standardisations stay."""
    import optax

    length = settings.rollout
    starts = rollout_windows(rows, train, length)
    if starts.size == 0:
        return params
    features = jnp.asarray(rows.features)
    labels = jnp.asarray(rows.labels).reshape(len(rows.labels), -1)
    scale = jnp.maximum(jnp.std(labels[train], axis=0), 1e-12)
    offsets = jnp.arange(length)

    def window_loss(weights, start):
        model = tuple(p.replace(weights=w) for p, w in zip(params, weights))
        y_hist, u_hist, _ = split_regressor(features[start], settings, n_y, n_u)
        _, _, u_future = split_regressor(features[start + offsets], settings, n_y, n_u)
        y_true = y_hist[-1] + jnp.cumsum(labels[start + offsets], axis=0)
        y_model = narx_rollout(model, y_hist, u_hist, u_future)
        return jnp.mean(((y_model - y_true) / scale) ** 2)

    def batch_loss(weights, batch):
        return jnp.mean(jax.vmap(lambda s: window_loss(weights, s))(batch))

    optimiser = optax.adam(settings.rollout_learning_rate)
    weights = tuple(p.weights for p in params)
    state = optimiser.init(weights)

    @jax.jit
    def update(weights, state, batch):
        grads = jax.grad(batch_loss)(weights, batch)
        updates, state = optimiser.update(grads, state, weights)
        return optax.apply_updates(weights, updates), state

    batch_size = min(settings.mlp.batch_size, starts.size)
    rng = np.random.default_rng(seed)
    for _ in range(settings.rollout_epochs):
        order = rng.permutation(starts)
        for b in range(starts.size // batch_size):  # whole batches: one compiled shape
            weights, state = update(weights, state,
                                    jnp.asarray(order[b * batch_size:(b + 1) * batch_size]))
    return tuple(p.replace(weights=w) for p, w in zip(params, weights))


def fit_narx(rows: LearningSet, train: np.ndarray, settings: NarxSettings, n_y: int, n_u: int,
             progress: bool = False) -> tuple:
    """The NARX model on the training rows ``train`` of ``rows``: one MLP ensemble per output
    channel (a tuple of [`MLPParams`][jaxmpc.surrogates.mlp.MLPParams], the controller's
    ``params``), fine-tuned on the multi-step loss when ``settings.loss`` asks."""
    features, labels = rows.features[train], np.asarray(rows.labels)[train].reshape(
        len(train), -1)
    if labels.shape[1] != n_y:
        raise ValueError(f"the NARX labels have {labels.shape[1]} channels; n_y = {n_y}")
    # Early stopping by time where the settings ask: the rows' samples, a gap of the lags.
    index = np.asarray(rows.decision_index)[train]
    params = tuple(fit_mlp(features, labels[:, i], settings.mlp, progress=progress,
                           decision_index=index, gap=settings.lags).params
                   for i in range(n_y))
    if settings.loss == "multi_step":
        params = multi_step_fit(params, rows, train, settings, n_y, n_u, settings.mlp.seed)
    return params


def fit_narx_record(y, u, settings: NarxSettings = NarxSettings(),
                    progress: bool = False) -> tuple:
    """[`fit_narx`][jaxmpc.learned_dynamics.fit_narx] on every row of one record ``y: (T, n_y)``, ``u: (T, n_u)``."""
    rows = narx_learning_set(y, u, settings.y_lags, settings.u_lags)
    y, u = np.asarray(y), np.asarray(u)
    return fit_narx(rows, np.arange(len(rows.labels)), settings, y.shape[1], u.shape[1],
                    progress)


def narx_predict_rows(params: tuple, features):
    """One-step differences ``(n_rows, n_y)`` of NARX rows ``features: (n_rows, width)``."""
    return jax.vmap(lambda f: jnp.stack([mlp_predict(p, f) for p in params]))(
        jnp.asarray(features))


@dataclasses.dataclass(frozen=True, eq=False)
class LearnedDynamicsController(PlannedController):
    """Receding-horizon economic control on a learned NARX model (module docstring).

    Its observation is ``(y_past: (N, n_y), u_past: (N, n_u))``, its ``params`` the tuple of
    fitted ensembles ([`fit_narx`][jaxmpc.learned_dynamics.fit_narx]), its objective the cost of the model's rollout, and
    its decision's row the NARX regressor of the decision (a row of its learning set).
    Build with [`make_learned_dynamics_controller`][jaxmpc.learned_dynamics.make_learned_dynamics_controller]."""

    narx: NarxSettings
    cost: Cost
    planner: ProfilePlanner
    n_y: int

    @property
    def n_features(self) -> int:
        """The width of the NARX regressor."""
        return self.narx.width(self.n_y, self.n_u)

    def check_params(self, params) -> None:
        if not isinstance(params, tuple) or len(params) != self.n_y or not all(
                isinstance(p, MLPParams) for p in params):
            raise ValueError(f"params must be a tuple of {self.n_y} fitted MLP ensembles "
                             f"(fit_narx); got {type(params).__name__}")
        for p in params:
            if p.n_features != self.n_features:
                raise ValueError(f"the NARX ensembles expect {p.n_features} regressors; the "
                                 f"controller's lags give {self.n_features}")

    def prepare(self, params, observation, phase):
        """``(params, y_hist, u_hist, phase)``: the model's history from the observation."""
        y_past, u_past = self.past_windows(observation)
        n = self.horizon
        y_hist = y_past[n - self.narx.y_lags:]
        u_hist = u_past[n - (self.narx.u_lags - 1):]
        return params, y_hist, u_hist, phase

    def objective(self, x, args):
        """The cost of the model's rollout under the flat plan ``x`` (``"members"``
        propagation: the mean of the members' rollout costs)."""
        params, y_hist, u_hist, phase = args
        u = self.planner.inputs(x, phase)
        if self.narx.propagation == "members":
            rollouts = member_rollouts(params, y_hist, u_hist, u)
            return jnp.mean(jax.vmap(lambda y: self.cost(y, u))(rollouts))
        return self.cost(narx_rollout(params, y_hist, u_hist, u), u)

    def row(self, x, args):
        """The NARX regressor of the decision: the history and the applied input."""
        _, y_hist, u_hist, _ = args
        u_k = self.planner.knots(x)[0]
        return jnp.concatenate([y_hist.reshape(-1), u_hist.reshape(-1), u_k])


def make_learned_dynamics_controller(narx: NarxSettings, planner: ProfilePlanner, cost: Cost,
                                     n_y: int) -> LearnedDynamicsController:
    """A learned-dynamics controller; the NARX lags must fit in the horizon's past window,
    and the cost is checked against the horizon and the channels."""
    if not isinstance(narx, NarxSettings):
        raise ValueError(f"narx must be NarxSettings; got {narx!r}")
    if not isinstance(planner, ProfilePlanner):
        raise ValueError(f"planner must be a ProfilePlanner (make_planner); got {planner!r}")
    if max(narx.y_lags, narx.u_lags - 1) > planner.horizon:
        raise ValueError(f"the NARX lags ({narx.y_lags}, {narx.u_lags}) must fit in the "
                         f"horizon's past window of {planner.horizon} samples")
    positive_int(n_y, "n_y")
    check_cost(cost, planner.horizon, n_y, planner.n_u)
    return LearnedDynamicsController(narx, cost, planner, int(n_y))


__all__ = ["LOSSES", "PROPAGATIONS", "LearnedDynamicsController", "NarxSettings", "fit_narx",
           "fit_narx_record", "make_learned_dynamics_controller", "member_rollouts",
           "narx_learning_set", "narx_rollout"]
