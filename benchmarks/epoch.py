"""The MLP ensemble's training, epoch by epoch, before and after: the same fit (the
beyond-steady surrogate's settings: 4 members of 128 x 128, batches of 256, on one CPU device
per core) on the same rows, each side a fresh process on its own checkout, alternated, with
the arithmetic it reaches. A side's first fit compiles (and is not timed); the timed fits
that follow reuse the compiled program (from the process, or read back from the side's
persistent compilation cache, as in a run): the per-epoch arithmetic and dispatch, not
compilation.

    python -m benchmarks.epoch --before-src /tmp/old [--after-src .] [--rows 39000]
        [--epochs 10] [--rounds 3] [--out benchmarks/epoch.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from pathlib import Path

from benchmarks.seed import ROOT
from benchmarks.sides import alternate, record_header
from jaxmpc.atomic import write_text_atomic

#: The fit of one side (argv: rows, epochs, fits): one untimed fit, then the timed ones; the
#: seconds of each timed fit, its validation losses and the settings, as JSON on stdout.
ONE_SIDE = """
import json, sys, time
from jaxmpc.closed_loop import use_cpu_cores
use_cpu_cores(None)
import jax
import numpy as np
from jaxmpc.compile_cache import use_compilation_cache
from jaxmpc.surrogates.mlp import MLPTrainSettings, fit_mlp
use_compilation_cache()  # as a run has it: a program rebuilt per fit is read back, not compiled
n_rows, epochs, fits = (int(a) for a in sys.argv[1:4])
rng = np.random.default_rng(0)
x = rng.normal(size=(n_rows, 20))
y = np.sin(x[:, 0]) + 0.1 * x[:, 1] ** 2
settings = MLPTrainSettings(widths=(128, 128), batch_size=256, max_epochs=epochs,
                            patience=10 * epochs, n_members=4)
fit_mlp(x, y, settings, progress=False)  # compiles
seconds, history = [], None
for _ in range(fits):
    start = time.perf_counter()
    fit = fit_mlp(x, y, settings, progress=False)
    seconds.append(time.perf_counter() - start)
    history = fit.history
print(json.dumps({"seconds": seconds, "history": history, "devices": jax.device_count(),
                  "widths": list(settings.widths), "batch_size": settings.batch_size,
                  "n_members": settings.n_members,
                  "validation_fraction": settings.validation_fraction}))
"""


def training_flops(n_features: int, widths: list[int], batch_size: int) -> int:
    """Floating-point operations of one minibatch step of one member: the layers'
    multiply-adds, twice (a multiply and an add) for the forward pass and twice again for
    each of the backward pass's two products (the inputs' and the weights' gradients)."""
    sizes = [n_features, *widths, 1]
    macs = sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))
    return 3 * 2 * batch_size * macs


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before-src", type=Path, required=True)
    parser.add_argument("--after-src", type=Path, default=ROOT)
    parser.add_argument("--rows", type=int, default=39000)
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--fits", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "epoch.json")
    args = parser.parse_args(argv)
    sides = {"before": args.before_src.resolve(), "after": args.after_src.resolve()}
    load_start = os.getloadavg()
    # Each side its own persistent cache, as a run's: the first fit compiles, a timed fit
    # reads back what it does not keep in the process.
    runs = alternate(sides, args.rounds, ONE_SIDE,
                     lambda side: [str(args.rows), str(args.epochs), str(args.fits)],
                     env_of=lambda side, work: {
                         "JAXMPC_COMPILATION_CACHE": str(work / f"xla_{side}")},
                     show=lambda side, run: str(run["seconds"]))
    first = runs["after"][0]
    n_train = args.rows - round(first["validation_fraction"] * args.rows)
    steps = n_train // first["batch_size"]
    flops_per_epoch = steps * first["n_members"] * training_flops(20, first["widths"],
                                                                 first["batch_size"])
    per_epoch = {side: [s / args.epochs for run in rows for s in run["seconds"]]
                 for side, rows in runs.items()}
    bench = {
        **record_header("epoch", args.before_src, args.after_src,
                        f"--rows {args.rows} --epochs {args.epochs} --rounds {args.rounds}"),
        "rows": args.rows, "training_rows": n_train, "epochs": args.epochs,
        "steps_per_epoch": steps, "devices": first["devices"],
        "settings": {k: first[k] for k in ("widths", "batch_size", "n_members")},
        "load_average": {"start": load_start, "end": os.getloadavg()},
        "seconds_per_epoch": per_epoch,
        "median_s_per_epoch": {side: statistics.median(v) for side, v in per_epoch.items()},
        "flops_per_epoch": flops_per_epoch,
        "gflops_per_s_per_device": {
            side: flops_per_epoch / statistics.median(v) / first["devices"] / 1e9
            for side, v in per_epoch.items()},
        "final_validation_loss": {side: rows[0]["history"][-1] for side, rows in runs.items()},
    }
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
