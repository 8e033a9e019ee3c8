"""What a user's first MLP fit of a process costs, most of it compilation: a small ensemble
(2 members, one hidden layer of 8) fitted for 3 epochs on 400 rows, in a fresh process
without a compilation cache, then the same fit again (compiled); the checkouts before and
after alternated, medians and ranges; both sides must fit the same weights.

    python -m benchmarks.mlp_cold_fit --before-src /tmp/old [--after-src .] [--rounds 3]
        [--out benchmarks/mlp_cold_fit.json]
"""

from __future__ import annotations

from benchmarks.sides import timed_calls

ONE_SIDE = """
import hashlib, json, time
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
from jaxmpc.surrogates.mlp import MLPTrainSettings, fit_mlp
rng = np.random.default_rng(1)
x = rng.uniform(-1, 1, (400, 6))
y = x[:, 0] ** 2 + 0.1 * x[:, 1]
settings = MLPTrainSettings(widths=(8,), max_epochs=3, n_members=2, batch_size=32,
                            dtype="float64")
seconds = []
for _ in range(2):
    start = time.perf_counter()
    fit = fit_mlp(x, y, settings, progress=False)
    seconds.append(time.perf_counter() - start)
leaves = jax.tree_util.tree_leaves(fit.params.weights)
digest = hashlib.sha256(b"".join(np.asarray(a).tobytes() for a in leaves)).hexdigest()
print(json.dumps({"seconds": seconds, "weights_sha256": digest}))
"""


def _agreed(runs: dict) -> dict:
    digests = {run["weights_sha256"] for rows in runs.values() for run in rows}
    if len(digests) != 1:
        raise RuntimeError(f"the sides fit different weights: {sorted(digests)}")
    return {"same_weights": True}


def main(argv=None) -> dict:
    return timed_calls("mlp_cold_fit", ONE_SIDE, ("first fit", "second fit"),
                       argv, __doc__.splitlines()[0], _agreed)


if __name__ == "__main__":
    main()
