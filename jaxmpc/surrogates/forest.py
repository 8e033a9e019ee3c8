"""Random Forest cost surrogate: fitted by scikit-learn, evaluated by pure JAX.

[`fit_forest`][jaxmpc.surrogates.forest.fit_forest] fits a ``RandomForestRegressor`` (optionally one per KMeans cluster, the
paper's piecewise variant). [`forest_to_jax`][jaxmpc.surrogates.forest.forest_to_jax] converts it once into arrays
([`ForestParams`][jaxmpc.surrogates.forest.ForestParams]), and [`forest_predict`][jaxmpc.surrogates.forest.forest_predict] walks every tree for a fixed number of
levels (the deepest tree's depth) with gathers only, so it is jit-able and vmap-able.

Exactness: scikit-learn casts inputs to float32 and compares ``x <= threshold`` with a float64
threshold. We store each threshold as the largest float32 not above it, which makes the float32
comparison give the same branch for every float32 input, points exactly on thresholds included.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from jaxmpc._lazy import jax, jnp, pytree_dataclass, static_field
from jaxmpc._checks import (NON_NEGATIVE, SEED, at_least, check_settings, check_spread_weight,
                            finite_array, positive_int, setting)
from jaxmpc.surrogates.base import Fitted, SurrogateKind, check_arrays, register_surrogate

if TYPE_CHECKING:  # scikit-learn is imported by a fit, not by loading a config (about 2 s)
    from sklearn.cluster import KMeans
    from sklearn.ensemble import RandomForestRegressor


class ClusteredForest:
    """scikit-learn reference model: ``KMeans`` routing to one ``RandomForestRegressor`` each."""

    def __init__(self, kmeans: KMeans | None, forests: list[RandomForestRegressor]):
        self.kmeans = kmeans
        self.forests = forests

    @property
    def n_features(self) -> int:
        return int(self.forests[0].n_features_in_)

    def cluster_of(self, features: np.ndarray) -> np.ndarray:
        if self.kmeans is None:
            return np.zeros(features.shape[0], dtype=int)
        centers = self.kmeans.cluster_centers_
        dist = ((features[:, None, :] - centers[None, :, :]) ** 2).sum(-1)
        return np.argmin(dist, axis=1)

    def predict(self, features) -> np.ndarray:
        features = np.asarray(features, dtype=float)
        clusters = self.cluster_of(features)
        out = np.empty(features.shape[0])
        for k, forest in enumerate(self.forests):
            rows = clusters == k
            if rows.any():
                out[rows] = forest.predict(features[rows])
        return out


@pytree_dataclass
class ForestParams:
    """Array form of a (clustered) forest: ``K`` clusters of ``E`` trees, ``M`` nodes in all.

    Each cluster's trees share one node table, laid out level by level across all trees (the
    roots first, then every tree's depth-1 nodes, ...) with the two children of a node next to
    each other, so the nodes visited together at one level of the lock-step walk lie close
    together in memory and a step is ``child = left + (x[feature] > threshold)``. A node record
    is two int32: the float32 threshold's bits and ``left << 8 | feature``; a leaf has
    threshold ``+inf`` and points to itself. One gather of a record per level.
    """

    centers: jax.Array  # (K, n_features)
    nodes: jax.Array  # (K, M, 2) int32: float32 threshold bits, left child << 8 | feature
    roots: jax.Array  # (K, E) int32
    value: jax.Array  # (K, M) float: leaf values (0 on internal nodes)
    spread_weight: jax.Array  # () float: predict mean + spread_weight * std over trees
    depth: int = static_field()  # static: levels to walk

    @property
    def n_features(self) -> int:
        return int(self.centers.shape[1])


#: Bits of a node record that hold the split feature (the rest hold the left child's index).
FEATURE_BITS = 8
MAX_FEATURES = 1 << FEATURE_BITS
MAX_NODES = 1 << (31 - FEATURE_BITS)


def fit_forest(
    features,
    labels,
    n_estimators: int = 100,
    max_leaf_nodes: int | None = 1200,
    n_clusters: int = 1,
    seed: int = 0,
    n_jobs: int = -1,
) -> ClusteredForest:
    """Fit the paper's surrogate.

    Args:
        features: ``(n_rows, n_features)``; labels: ``(n_rows,)``.
        n_clusters: 1 for a single forest; ``K > 1`` fits ``KMeans(K)`` on the features and one
            forest per cluster (the paper's piecewise variant).
        seed: seeds KMeans and the forests.
    """
    from sklearn.cluster import KMeans
    from sklearn.ensemble import RandomForestRegressor

    features = finite_array(features, "features", ndim=2)
    labels = finite_array(labels, "labels", ndim=1)
    if labels.shape[0] != features.shape[0]:
        raise ValueError(
            f"features and labels must have the same number of rows; got {features.shape[0]} "
            f"and {labels.shape[0]}"
        )
    positive_int(n_estimators, "n_estimators")
    positive_int(n_clusters, "n_clusters")
    if max_leaf_nodes is not None:
        positive_int(max_leaf_nodes, "max_leaf_nodes", minimum=2)

    def one_forest(x, y, k):
        forest = RandomForestRegressor(
            n_estimators=n_estimators,
            max_leaf_nodes=max_leaf_nodes,
            random_state=seed + k,
            n_jobs=n_jobs,
        )
        return forest.fit(x, y)

    if n_clusters == 1:
        return ClusteredForest(None, [one_forest(features, labels, 0)])
    kmeans = KMeans(n_clusters=n_clusters, random_state=seed, n_init=4).fit(features)
    model = ClusteredForest(kmeans, [])
    clusters = model.cluster_of(features)
    for k in range(n_clusters):
        rows = clusters == k
        if rows.sum() < 2:
            raise ValueError(f"cluster {k} holds {rows.sum()} rows; use fewer n_clusters")
        model.forests.append(one_forest(features[rows], labels[rows], k))
    return model


def _threshold_float32_down(threshold: np.ndarray) -> np.ndarray:
    t32 = threshold.astype(np.float32)
    above = t32.astype(np.float64) > threshold
    t32[above] = np.nextafter(t32[above], np.float32(-np.inf))
    return t32


def _node_table(trees) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One cluster's trees as a level-major node table ``(records (M, 2), roots (E,), values)``
    with siblings adjacent (see [`ForestParams`][jaxmpc.surrogates.forest.ForestParams])."""
    # Breadth-first over all trees at once: level d holds every tree's depth-d nodes, in tree
    # order, and each internal node's children are appended as an adjacent (left, right) pair.
    level = [(e, 0) for e in range(len(trees))]
    order = list(level)
    while level:
        level = [(e, child) for e, i in level if trees[e].children_left[i] >= 0
                 for child in (trees[e].children_left[i], trees[e].children_right[i])]
        order.extend(level)
    if len(order) > MAX_NODES:
        raise ValueError(f"forest too large for the node table: {len(order)} nodes per cluster "
                         f"(at most {MAX_NODES})")
    new_index = [dict() for _ in trees]
    for row, (e, i) in enumerate(order):
        new_index[e][i] = row
    records = np.zeros((len(order), 2), np.int32)
    values = np.zeros(len(order), np.float64)
    for row, (e, i) in enumerate(order):
        tree = trees[e]
        if tree.children_left[i] >= 0:
            threshold = _threshold_float32_down(np.array([tree.threshold[i]]))[0]
            left, feature = new_index[e][tree.children_left[i]], int(tree.feature[i])
        else:
            threshold, left, feature = np.float32(np.inf), row, 0
        records[row, 0] = np.float32(threshold).view(np.int32)
        records[row, 1] = (left << FEATURE_BITS) | feature
        values[row] = tree.value[i, 0, 0]
    roots = np.array([new_index[e][0] for e in range(len(trees))], np.int32)
    return records, roots, values


def forest_to_jax(model: ClusteredForest, spread_weight: float = 0.0) -> ForestParams:
    """Convert a fitted [`ClusteredForest`][jaxmpc.surrogates.forest.ClusteredForest] into [`ForestParams`][jaxmpc.surrogates.forest.ForestParams] (done once).

    Args:
        spread_weight: ``kappa`` in ``predict = mean + kappa * std`` over the trees. 0 (default)
            gives scikit-learn's prediction. A positive value makes the cost pessimistic where
            the trees disagree (little data), which counters the optimiser's tendency to pick
            profiles whose cost the forest underestimates (the "winner's curse" of a search over
            a noisy model): the more search, the larger that bias.
    """
    check_spread_weight(spread_weight)
    trees = [[est.tree_ for est in forest.estimators_] for forest in model.forests]
    if len({len(forest) for forest in trees}) != 1:
        raise ValueError("all clusters must have the same number of trees")
    if model.n_features > MAX_FEATURES:
        raise ValueError(f"at most {MAX_FEATURES} features; got {model.n_features}")
    tables = [_node_table(forest) for forest in trees]
    n_nodes = max(records.shape[0] for records, _, _ in tables)
    # Pad clusters to a common node count with self-pointing leaves of value 0 (never reached).
    records = np.zeros((len(tables), n_nodes, 2), np.int32)
    records[:, :, 0] = np.float32(np.inf).view(np.int32)
    records[:, :, 1] = np.arange(n_nodes, dtype=np.int32) << FEATURE_BITS
    values = np.zeros((len(tables), n_nodes))
    for k, (rec, _, val) in enumerate(tables):
        records[k, : rec.shape[0]] = rec
        values[k, : val.shape[0]] = val
    roots = np.stack([r for _, r, _ in tables])
    depth = max(t.max_depth for forest in trees for t in forest)
    centers = (
        np.zeros((1, model.n_features))
        if model.kmeans is None
        else np.asarray(model.kmeans.cluster_centers_, dtype=np.float64)
    )
    float_dtype = jnp.asarray(0.0).dtype  # float64 under jax_enable_x64, else float32
    return ForestParams(
        jnp.asarray(centers, float_dtype),
        jnp.asarray(records),
        jnp.asarray(roots),
        jnp.asarray(values, float_dtype),
        jnp.asarray(spread_weight, float_dtype),
        int(depth),
    )


def forest_predict(params: ForestParams, features):
    """Predicted cost for one regressor ``features: (n_features,)`` -> scalar: the mean over
    trees (scikit-learn's ``predict``) plus ``spread_weight`` times their standard deviation.

    Walks all trees of the selected cluster in lock-step for ``params.depth`` levels.
    """
    if jnp.shape(features) != (params.n_features,):
        raise ValueError(f"forest_predict: features must have shape ({params.n_features},) "
                         f"(one regressor); got {jnp.shape(features)}")
    if params.centers.shape[0] == 1:
        cluster = jnp.int32(0)
    else:
        cluster = jnp.argmin(jnp.sum((features[None, :] - params.centers) ** 2, axis=1))
    x32 = features.astype(jnp.float32)
    # Gather (cluster, node) directly: slicing a cluster out first would copy the whole
    # table per evaluation under vmap. Indices are valid by construction.
    in_bounds = "promise_in_bounds"

    feature_mask = MAX_FEATURES - 1

    def descend(_, state):
        node, record = state
        threshold = jax.lax.bitcast_convert_type(record[:, 0], jnp.float32)
        feature, left = record[:, 1] & feature_mask, record[:, 1] >> FEATURE_BITS
        # scikit-learn goes left where x <= threshold; the right child sits next to the left.
        goes_right = x32.at[feature].get(mode=in_bounds) > threshold
        child = left + goes_right.astype(jnp.int32)
        return child, params.nodes.at[cluster, child].get(mode=in_bounds)  # (E,), (E, 2)

    # The record of the node each tree stands on is carried, so a level is one gather of the
    # children's records (walking to the leaves of trees that are already there: a leaf
    # points to itself). Stopping early once every tree is at its leaf (a row's deepest path
    # is ~16 of the paper's 27 levels) was tried: under vmap the stop waits for the deepest
    # row of the batch, and the closed loop ran slower (a scratch run at 100 states: 32 s
    # against 21 s).
    roots = params.roots[cluster]
    leaves, _ = jax.lax.fori_loop(0, params.depth, descend,
                                  (roots, params.nodes.at[cluster, roots].get(mode=in_bounds)))
    per_tree = params.value.at[cluster, leaves].get(mode=in_bounds)
    mean = jnp.mean(per_tree)
    return mean + params.spread_weight * jnp.sqrt(jnp.mean((per_tree - mean) ** 2))


@dataclasses.dataclass(frozen=True)
class ForestSettings:
    """Fit settings of the forest surrogate (``[surrogate.forest]``).

    Attributes:
        n_estimators: trees of scikit-learn's ``RandomForestRegressor``.
        max_leaf_nodes: leaves per tree of scikit-learn's ``RandomForestRegressor``.
        n_clusters: 1 for one forest; ``K > 1`` is the paper's piecewise KMeans variant.
        seed: seeds KMeans and the forests.
        spread_weight: predict ``mean + spread_weight * std`` over the trees (see
            [`forest_to_jax`][jaxmpc.surrogates.forest.forest_to_jax]).
    """

    n_estimators: int = setting(100, at_least(1))
    max_leaf_nodes: int = setting(1200, at_least(2))
    n_clusters: int = setting(1, at_least(1))
    seed: int = setting(0, SEED)
    spread_weight: float = setting(0.0, NON_NEGATIVE)

    def __post_init__(self):
        check_settings(self)


def _fit(features, labels, settings: ForestSettings, progress: bool = False) -> Fitted:
    host_model = fit_forest(features, labels, settings.n_estimators, settings.max_leaf_nodes,
                           settings.n_clusters, settings.seed)
    return Fitted(forest_to_jax(host_model, settings.spread_weight), host_model)


_ARRAYS = ("centers", "nodes", "roots", "value", "spread_weight")


def _to_arrays(params: ForestParams):
    return {f: np.asarray(getattr(params, f)) for f in _ARRAYS}, {"depth": int(params.depth)}


def _from_arrays(arrays, static) -> ForestParams:
    check_arrays(arrays, _ARRAYS, "forest")
    depth = static.get("depth") if isinstance(static, dict) else None
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise ValueError(f"forest: depth must be an integer >= 0; got {depth!r}")
    nodes = np.asarray(arrays["nodes"])
    if nodes.ndim != 3 or nodes.shape[2] != 2 or nodes.dtype != np.int32:
        raise ValueError(f"forest: nodes must be int32 of shape (K, M, 2); got {nodes.dtype} "
                         f"{nodes.shape}")
    check_node_table(arrays, depth)
    return ForestParams(*(jnp.asarray(arrays[f]) for f in _ARRAYS), depth)


def check_node_table(arrays, depth: int) -> None:
    """``ValueError`` unless a forest's arrays agree with each other and with ``depth``:
    shapes ``centers (K, F)``, ``roots (K, E)``, ``value (K, M)`` beside ``nodes (K, M, 2)``;
    every root, child and split feature in range (the jitted walk gathers without bounds
    checks, and XLA would clamp a bad index silently); and ``depth`` the depth of the
    deepest tree, walked here level by level (a bigger one would walk a decision that
    long)."""
    nodes, centers = np.asarray(arrays["nodes"]), np.asarray(arrays["centers"])
    roots, value = np.asarray(arrays["roots"]), np.asarray(arrays["value"])
    n_clusters, n_nodes = nodes.shape[:2]
    if (centers.ndim != 2 or roots.ndim != 2 or centers.shape[0] != n_clusters
            or roots.shape[0] != n_clusters or value.shape != nodes.shape[:2]
            or np.asarray(arrays["spread_weight"]).shape != ()):
        raise ValueError(f"forest: arrays of disagreeing shapes: centers {centers.shape}, "
                         f"nodes {nodes.shape}, roots {roots.shape}, value {value.shape}")
    feature = nodes[:, :, 1] & (MAX_FEATURES - 1)
    left = nodes[:, :, 1] >> FEATURE_BITS
    leaf = np.isposinf(nodes[:, :, 0].view(np.float32))
    right = np.where(leaf, left, left + 1)
    if (np.any(roots < 0) or np.any(roots >= n_nodes) or np.any(left < 0)
            or np.any(right >= n_nodes) or np.any(feature[~leaf] >= centers.shape[1])):
        raise ValueError("forest: a root, child or split feature index is out of range of "
                         f"the node table ({n_nodes} nodes, {centers.shape[1]} features)")
    frontier = [(k, r) for k in range(n_clusters) for r in np.unique(roots[k])]
    clusters = np.array([k for k, _ in frontier], dtype=np.int64)
    here = np.array([r for _, r in frontier], dtype=np.int64)
    levels = 0
    while here.size:
        internal = ~leaf[clusters, here]
        clusters, parents = clusters[internal], here[internal]
        if not parents.size:
            break
        levels += 1
        if levels > n_nodes:
            raise ValueError("forest: the node table has a cycle")
        clusters = np.concatenate([clusters, clusters])
        here = np.concatenate([left[clusters[:parents.size], parents],
                               right[clusters[:parents.size], parents]])
    if depth != levels:
        raise ValueError(f"forest: depth = {depth} in the header, but its trees are "
                         f"{levels} levels deep")


def host_predict(params, host_model: ClusteredForest):
    """One row through the fitted scikit-learn model (the paper's stack's way), single
    threaded: joblib's threads only add overhead to a one-row predict. ``params`` unused."""
    for forest in host_model.forests:
        forest.n_jobs = 1
    model = host_model.forests[0] if host_model.kmeans is None else host_model
    return lambda row: float(model.predict(np.asarray(row)[None, :])[0])


FOREST = register_surrogate(SurrogateKind(
    name="forest", settings=ForestSettings, params_type=ForestParams, fit=_fit,
    predict=forest_predict, to_arrays=_to_arrays, from_arrays=_from_arrays,
    mean_params=lambda p: p.replace(spread_weight=jnp.zeros_like(p.spread_weight)),
    differentiable=False,
    smoke_settings={"n_estimators": 5, "max_leaf_nodes": 100}, host_predict=host_predict))
