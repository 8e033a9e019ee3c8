"""Beyond the paper: beat the CSTR's best steady state from data alone, beside the
perfect-model yardstick.

``jaxmpc study`` judges a setting over data seeds x initial states (variants, data seeds,
reuse of earlier runs and of an earlier yardstick, the artifact path: see ``jaxmpc study
--help``). What this example adds is its own: the perfect-model yardstick of the CSTR
(``examples/reference_controller.py``'s ``free`` setting: all inputs free, ``alpha = 0.3``,
on the true model), run on the study's states and windows when no earlier summary gives it
(about 30 minutes on 2 cores). It takes the same options as ``jaxmpc study``::

    python examples/beyond_steady.py [CONFIG] [--out runs/beyond_steady_study]
        [--no-reference] [--artifact PATH] [--variants NAME ...] [--keep-from PATH]
        [--yardstick-from PATH] [--data-seeds SEED ...]
"""

from __future__ import annotations

import sys
from pathlib import Path

from jaxmpc.cli import main as jaxmpc_main

sys.path.insert(0, str(Path(__file__).resolve().parent))
import reference_controller  # noqa: E402  (the yardstick, a sibling example)


def yardstick_run(config, states, out: Path, settings=None) -> dict:
    """The perfect-model yardstick on ``states`` over the study's windows and length."""
    settings = settings or {"free": reference_controller.SETTINGS["free"]}
    ref = reference_controller.run(list(settings), out, config.study.t_final,
                                   settings=settings, initial_states=states,
                                   windows=config.study.windows, progress=False)
    ref = next(iter(ref.values()))
    return {"name": "perfect model, all inputs free, alpha 0.3", "average": ref["average"],
            "per_state": ref["per_state"], "run_s": ref["run_s_including_compile"]}


def main(argv=None, reference_settings=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    no_reference = "--no-reference" in argv
    argv = [a for a in argv if a != "--no-reference"]
    if not argv or argv[0].startswith("-"):
        argv = ["beyond_steady", *argv]
    out = Path(argv[argv.index("--out") + 1]) if "--out" in argv else Path(
        "runs/beyond_steady_study")
    yardstick = None if no_reference else (lambda config, states: yardstick_run(
        config, states, out / "reference", reference_settings))
    return jaxmpc_main(["study", *argv, "--out", str(out)], yardstick_run=yardstick)


if __name__ == "__main__":
    raise SystemExit(main())
