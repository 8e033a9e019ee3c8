"""Run the shipped configs and commit their metrics: the artifacts of the README's results
table (``docs/results/configs/<name>.json``, each the run's ``metrics.json``) and the
figures of the paper's settings (``docs/figures/<name>_closed_loop.png``, ``_diagnostics``).

    python -m benchmarks.configs [--configs paper_dof2 ...] [--runs runs/configs]
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from jaxmpc.config import load_config
from jaxmpc.experiment import run_experiment
from jaxmpc.pipeline import enable_x64

ROOT = Path(__file__).resolve().parent.parent
#: The shipped configs whose metrics are the results table's columns, in its order.
RESULT_CONFIGS = ("paper_dof2", "paper_dof4", "mlp_dof2", "mlp_wide", "mlp_dof4")
FIGURES = ("paper_dof2", "paper_dof4")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", default=list(RESULT_CONFIGS))
    parser.add_argument("--runs", default="runs/configs")
    args = parser.parse_args(argv)
    enable_x64()
    results = ROOT / "docs" / "results" / "configs"
    results.mkdir(parents=True, exist_ok=True)
    for name in args.configs:
        out = Path(args.runs) / name
        # A built-in setting, or one of the surrogate comparison's override files.
        variant = ROOT / "studies" / "surrogates" / f"{name}.toml"
        run_experiment(load_config(variant if variant.is_file() else name), out, force=True)
        shutil.copyfile(out / "metrics.json", results / f"{name}.json")
        if name in FIGURES:
            for figure in ("closed_loop", "diagnostics"):
                shutil.copyfile(out / f"{figure}.png",
                                ROOT / "docs" / "figures" / f"{name}_{figure}.png")


if __name__ == "__main__":
    main()
