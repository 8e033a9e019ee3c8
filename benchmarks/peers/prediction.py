"""How well each learned model predicts the horizon cost a decision minimises, on windows of a
record neither model saw.

    python -m benchmarks.peers.prediction [--config beyond_steady] [--seeds 9 10 11]
        [--budget 98000] [--windows 2000] [--out benchmarks/peers/prediction_cstr.json]

Per data seed, both models learn from the same record, the side by side's (``--budget``
excitation samples of the config's family and seed, no rounds): our cost model (the config's
surrogate on the config's features) and the learned-dynamics peer's NARX ensemble
(:data:`benchmarks.peers.common.NARX`). Both are then asked for the cost of ``--windows``
windows, evenly spaced, of the validation record (data seed
:data:`~benchmarks.peers.side_by_side.VALIDATION_SEED`, which tunes the peers and is never
evaluated): ours reads it off the window's features, the NARX model rolls out ``N`` steps from
the window's past under its recorded future input and scores the rollout with the same cost.
The true cost is the recorded one. This is the quantity a decision ranks plans by, so it says
how much of a method's closed-loop figure its model explains.
"""

from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc.learned_dynamics import fit_narx_record, narx_rollout
from benchmarks.peers.common import (
    NARX,
    ROOT,
    VALIDATION_SEED,
    checkout_commit,
    peer_setup,
)
from jaxmpc.closed_loop import use_cpu_cores
from jaxmpc.config import load_config
from jaxmpc.diagnostics import fit_metrics
from jaxmpc.persistence import write_text_atomic
from jaxmpc.pipeline import collect_data, train


def narx_costs(params, cost, y, u, ks, horizon: int) -> np.ndarray:
    """The NARX model's cost of the window at each decision index ``ks: (W,)`` of the record
    ``y: (T, n_y)``, ``u: (T, n_u)``: its ``horizon``-step rollout from ``y[k-p+1..k]``,
    ``u[k-q+1..k-1]`` under ``u[k..k+N-1]``, scored with ``cost``."""
    p, q = NARX.y_lags, NARX.u_lags
    y, u = jnp.asarray(y), jnp.asarray(u)

    def one(k):
        y_hist = jax.lax.dynamic_slice_in_dim(y, k - p + 1, p)
        u_hist = jax.lax.dynamic_slice_in_dim(u, k - q + 1, q - 1)
        u_future = jax.lax.dynamic_slice_in_dim(u, k, horizon)
        return cost(narx_rollout(params, y_hist, u_hist, u_future), u_future)

    return np.asarray(jax.jit(jax.vmap(one))(jnp.asarray(ks)))


def prediction_errors(truth, predicted) -> dict:
    """:func:`~jaxmpc.diagnostics.fit_metrics` of ``predicted: (W,)`` against ``truth: (W,)``,
    and two that a few runaway predictions cannot dominate: the median absolute error and
    the share of windows whose error exceeds the true cost's standard deviation (a rollout
    that runs away from the record counts there, however far it runs)."""
    error = np.abs(np.asarray(predicted, float) - np.asarray(truth, float))
    finite = np.isfinite(error)
    return {**fit_metrics(np.asarray(truth)[finite], np.asarray(predicted)[finite]),
            "median_abs_error": float(np.median(np.where(finite, error, np.inf))),
            "share_beyond_std": float(np.mean(~finite | (error > np.std(truth)))),
            "n_nonfinite": int(np.sum(~finite))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="beyond_steady")
    parser.add_argument("--seeds", type=int, nargs="+", default=[9, 10, 11])
    parser.add_argument("--budget", type=int, default=98000)
    parser.add_argument("--windows", type=int, default=2000)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/peers/prediction_cstr.json")
    args = parser.parse_args(argv)
    if args.windows < 1 or args.budget < 1:
        parser.error(f"--windows and --budget must be >= 1; got {args.windows}, {args.budget}")
    use_cpu_cores()
    jax.config.update("jax_enable_x64", True)
    config = load_config(args.config)
    validation = peer_setup(config, VALIDATION_SEED, args.budget, validation=True)
    held_out = collect_data(validation, progress=False)
    rows = held_out.learning_set
    pick = np.unique(np.linspace(0, len(rows.labels) - 1, args.windows).astype(int))
    features, truth, ks = rows.features[pick], rows.labels[pick], rows.decision_index[pick]
    horizon = config.features.horizon
    per_seed = {}
    for seed in args.seeds:
        setup = peer_setup(config, seed, args.budget)
        trained = train(setup)  # no rounds: the record alone
        predict = jax.jit(jax.vmap(lambda f: trained.fitted.predict(trained.params, f)))
        ours = np.asarray(predict(jnp.asarray(features)))
        start = time.perf_counter()
        narx_params = fit_narx_record(trained.data.y, trained.data.u, NARX)
        narx_fit_s = time.perf_counter() - start
        narx = narx_costs(narx_params, setup.cost, held_out.y, held_out.u, ks, horizon)
        per_seed[str(seed)] = {"ours": prediction_errors(truth, ours),
                               "learned_dynamics": prediction_errors(truth, narx),
                               "narx_fit_s": narx_fit_s}
        print(seed, {m: round(per_seed[str(seed)][m]["mae"], 5)
                     for m in ("ours", "learned_dynamics")}, flush=True)
    out = {"date": time.strftime("%Y-%m-%d"), "commit": checkout_commit(),
           "machine": f"{platform.machine()}, {len(jax.devices())} CPU devices",
           "command": "python -m benchmarks.peers.prediction "
                      + shlex.join(sys.argv[1:] if argv is None else argv),
           "config": args.config, "plant_samples": args.budget,
           "validation_seed": VALIDATION_SEED, "windows": len(pick),
           "true_cost": {"mean": float(truth.mean()), "std": float(truth.std())},
           "seeds": per_seed}
    write_text_atomic(args.out, json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
