"""Random Forest cost surrogate: fitted by scikit-learn, evaluated by pure JAX.

:func:`fit_forest` fits a ``RandomForestRegressor`` (optionally one per KMeans cluster, the
paper's piecewise variant). :func:`forest_to_jax` converts it once into arrays
(:class:`ForestParams`), and :func:`forest_predict` walks every tree for a fixed number of
levels (the deepest tree's depth) with gathers only, so it is jit-able and vmap-able.

Exactness: scikit-learn casts inputs to float32 and compares ``x <= threshold`` with a float64
threshold. We store each threshold as the largest float32 not above it, which makes the float32
comparison give the same branch for every float32 input, points exactly on thresholds included.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from sklearn.cluster import KMeans
from sklearn.ensemble import RandomForestRegressor

from jaxmpc._checks import finite_array, positive_int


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


class ForestParams(NamedTuple):
    """Array form of a (clustered) forest: ``K`` clusters of ``E`` trees, ``M`` nodes in all.

    Each cluster's trees share one node table, laid out level by level across all trees (the
    roots first, then every tree's depth-1 nodes, ...), so the nodes visited together at one
    level of the lock-step walk lie close together in memory. A node record is
    ``(feature, threshold bits, left, right)`` in one int32 row, so each level costs one gather
    of records and one of the input. Leaves point to themselves.
    """

    centers: jax.Array  # (K, n_features)
    nodes: jax.Array  # (K, M, 4) int32: feature, float32 threshold bits, left, right
    roots: jax.Array  # (K, E) int32
    value: jax.Array  # (K, M) float: leaf values (0 on internal nodes)
    spread_weight: jax.Array  # () float: predict mean + spread_weight * std over trees
    depth: int  # static: levels to walk

    @property
    def n_features(self) -> int:
        return int(self.centers.shape[1])


jax.tree_util.register_pytree_node(
    ForestParams,
    lambda p: (tuple(p[:5]), p.depth),
    lambda depth, leaves: ForestParams(*leaves, depth),
)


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
    """One cluster's trees as a level-major node table ``(records (M, 4), roots (E,), values)``."""
    tree_of, local, depth_of = [], [], []
    for e, tree in enumerate(trees):
        depth = np.zeros(tree.node_count, np.int64)
        for i in range(tree.node_count):  # children always follow their parent in sklearn
            for child in (tree.children_left[i], tree.children_right[i]):
                if child >= 0:
                    depth[child] = depth[i] + 1
        tree_of.append(np.full(tree.node_count, e))
        local.append(np.arange(tree.node_count))
        depth_of.append(depth)
    tree_of, local, depth_of = map(np.concatenate, (tree_of, local, depth_of))
    order = np.lexsort((local, tree_of, depth_of))  # by depth, then tree, then sklearn order
    offsets = np.concatenate([[0], np.cumsum([t.node_count for t in trees])])
    new_index = np.empty(order.size, np.int64)
    new_index[order] = np.arange(order.size)
    records = np.zeros((order.size, 4), np.int32)
    values = np.zeros(order.size, np.float64)
    for e, tree in enumerate(trees):
        rows = new_index[offsets[e] : offsets[e + 1]]
        internal = tree.children_left >= 0
        thresholds = np.where(internal, _threshold_float32_down(tree.threshold), np.inf)
        left = np.where(internal, new_index[offsets[e] + np.maximum(tree.children_left, 0)], rows)
        right = np.where(internal, new_index[offsets[e] + np.maximum(tree.children_right, 0)], rows)
        records[rows, 0] = np.where(internal, tree.feature, 0)
        records[rows, 1] = thresholds.astype(np.float32).view(np.int32)
        records[rows, 2] = left
        records[rows, 3] = right
        values[rows] = tree.value[:, 0, 0]
    roots = new_index[offsets[:-1]].astype(np.int32)
    return records, roots, values


def forest_to_jax(model: ClusteredForest, spread_weight: float = 0.0) -> ForestParams:
    """Convert a fitted :class:`ClusteredForest` into :class:`ForestParams` (done once).

    Args:
        spread_weight: ``kappa`` in ``predict = mean + kappa * std`` over the trees. 0 (default)
            gives scikit-learn's prediction. A positive value makes the cost pessimistic where
            the trees disagree (little data), which counters the optimiser's tendency to pick
            profiles whose cost the forest underestimates (the "winner's curse" of a search over
            a noisy model): the more search, the larger that bias.
    """
    if not (np.isfinite(spread_weight) and spread_weight >= 0):
        raise ValueError(f"spread_weight must be finite and >= 0; got {spread_weight!r}")
    trees = [[est.tree_ for est in forest.estimators_] for forest in model.forests]
    if len({len(forest) for forest in trees}) != 1:
        raise ValueError("all clusters must have the same number of trees")
    tables = [_node_table(forest) for forest in trees]
    n_nodes = max(records.shape[0] for records, _, _ in tables)
    # Pad clusters to a common node count with self-pointing leaves of value 0 (never reached).
    records = np.zeros((len(tables), n_nodes, 4), np.int32)
    records[:, :, 2] = records[:, :, 3] = np.arange(n_nodes, dtype=np.int32)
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
    if params.centers.shape[0] == 1:
        cluster = jnp.int32(0)
    else:
        cluster = jnp.argmin(jnp.sum((features[None, :] - params.centers) ** 2, axis=1))
    x32 = features.astype(jnp.float32)
    # Gather (cluster, node) directly: slicing a cluster out first would copy the whole
    # table per evaluation under vmap. Indices are valid by construction.
    in_bounds = "promise_in_bounds"

    def descend(_, node):
        record = params.nodes.at[cluster, node].get(mode=in_bounds)  # (E, 4)
        threshold = jax.lax.bitcast_convert_type(record[:, 1], jnp.float32)
        goes_left = x32.at[record[:, 0]].get(mode=in_bounds) <= threshold
        return jnp.where(goes_left, record[:, 2], record[:, 3])

    leaves = jax.lax.fori_loop(0, params.depth, descend, params.roots[cluster])
    per_tree = params.value.at[cluster, leaves].get(mode=in_bounds)
    mean = jnp.mean(per_tree)
    return mean + params.spread_weight * jnp.sqrt(jnp.mean((per_tree - mean) ** 2))
