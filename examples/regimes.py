"""Which regime each closed loop of a run ends in: a study run's (or ``jaxmpc run``'s) folder
read back, per initial state the long-run mean y, the mean predicted and realised horizon
cost and the input's dominant period (:func:`jaxmpc.diagnostics.regimes`).

    python examples/regimes.py RUN_DIR [--window 10 30] [--out PATH]

``RUN_DIR`` holds ``metrics.json`` and ``closed_loop.npz``. A state whose learned cost
predicts its own regime worse than the others' (a higher predicted cost) and stays in it is
held there by the search, not by the surrogate.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from jaxmpc.config import config_from_dict
from jaxmpc.diagnostics import regimes
from jaxmpc.atomic import write_text_atomic


def read_regimes(run_dir: Path, window, trust_factories: bool = False) -> dict:
    """The regimes of ``run_dir``'s closed loops. The sample time is the run's own
    (``metrics.json``); an older run that does not record it is read from its config's plant,
    which for a factory string means running that file's code: only with
    ``trust_factories``."""
    metrics = json.loads((run_dir / "metrics.json").read_text())
    record = np.load(run_dir / "closed_loop.npz")
    tau = metrics.get("tau")
    if tau is None:
        config = config_from_dict(metrics["config"])
        if config.plant.factory and not trust_factories:
            raise ValueError(f"{run_dir}: its config's plant is the factory "
                             f"{config.plant.factory!r}, which runs that file's code; pass "
                             f"--trust-factories to allow it")
        tau = config.plant.build(config.base_dir).plant.tau
    rows = regimes(record["y"], record["u"], record["predicted_cost"], record["realised_cost"],
                   tau, window)
    return {"run": str(run_dir), "window": list(map(float, window)), "tau": tau,
            "per_state": [{"initial_state": x0, **row}
                          for x0, row in zip(metrics["initial_states"], rows)]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--window", type=float, nargs=2, default=(10.0, 30.0))
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--trust-factories", action="store_true",
                        help="allow running the plant factory a results folder's config names")
    args = parser.parse_args(argv)
    if not (args.run_dir / "closed_loop.npz").is_file():
        parser.error(f"run_dir {args.run_dir}: no closed_loop.npz")
    try:
        summary = read_regimes(args.run_dir, args.window, args.trust_factories)
    except ValueError as err:
        parser.error(str(err))
    text = json.dumps(summary, indent=2)
    if args.out:
        write_text_atomic(args.out, text)
    for row in summary["per_state"]:
        print(f"{row['initial_state']}: mean y {row['mean_y']:.4f}, predicted "
              f"{row['predicted_cost']:.4f}, realised {row['realised_cost']:.4f}, input "
              f"period {row['input_period']:.2f} ({row['input_period_samples']:.0f} samples)")


if __name__ == "__main__":
    main()
