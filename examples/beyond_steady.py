"""Beyond the paper: beat the CSTR's best steady state from data alone, as a distribution.

Runs ``configs/beyond_steady.toml``'s ``[study]`` (:func:`jaxmpc.study.run_study`: every
variant over 5 data seeds x (9 reference + 20 random) initial states, 30 time units each,
headline the long-run mean y over [10, 30]) and, on the same states and windows, the
perfect-model yardstick (``examples/reference_controller.py``'s ``free`` setting: all inputs
free, ``alpha = 0.3``, on the true model). Writes ``beyond_steady_study.json`` (the study's
summary plus the reference, and each seed's fraction of it), ``study.md`` and
``study.png`` to ``--out``; ``--artifact`` also copies the JSON where the README's tables
are rendered from (``docs/results/beyond_steady_study.json``).

    python examples/beyond_steady.py [--config configs/beyond_steady.toml]
        [--out runs/beyond_steady_study] [--no-reference] [--artifact PATH]
        [--variants NAME ...] [--keep-from PATH] [--reference-from PATH]
        [--data-seeds SEED ...]

``--variants`` runs only the named variants; the JSON then holds them and every other
variant already complete in ``--out`` (in the config's order). ``--keep-from`` takes the
variants of an earlier JSON (usually the committed artifact) that the config would run
exactly (:func:`jaxmpc.study.earlier_variants`: same config, same overrides) instead of
running them, and reports them too. ``--reference-from`` takes the perfect-model yardstick
of an earlier JSON instead of running it (about 30 minutes on 2 cores), when its states and
windows are the study's.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from jaxmpc.config import ExperimentConfig, load_config
from jaxmpc.experiment import enable_x64
from jaxmpc.persistence import write_text_atomic
from jaxmpc.study import (complete_variants, earlier_variants, plot_study, run_study,
                          study_setups, study_table)

sys.path.insert(0, str(Path(__file__).resolve().parent))
import reference_controller  # noqa: E402  (the yardstick, a sibling example)

ROOT = Path(__file__).resolve().parents[1]


def reference_run(config: ExperimentConfig, states, out: Path, settings=None) -> dict:
    """The perfect-model yardstick on ``states`` over the study's windows and length; reuses
    ``out/reference.json`` when it was run on the same states and windows."""
    study = config.study
    windows = [list(map(float, w)) for w in study.windows]
    path = out / "reference.json"
    if path.is_file():
        earlier = json.loads(path.read_text())["free"]
        if earlier.get("initial_states") == states and earlier.get("windows") == windows:
            return earlier
    settings = settings or {"free": reference_controller.SETTINGS["free"]}
    return reference_controller.run(["free"], out, study.t_final, settings=settings,
                                    initial_states=states, windows=study.windows,
                                    progress=False)["free"]


def run(config: ExperimentConfig, out_dir, reference: bool = True, reference_settings=None,
        progress: bool = True, earlier: dict | None = None,
        earlier_reference: dict | None = None) -> dict:
    """The study and its yardstick; returns what ``beyond_steady_study.json`` holds.
    ``earlier``: an earlier such summary whose variants are reported instead of run where the
    config would run them exactly (:func:`jaxmpc.study.earlier_variants`).
    ``earlier_reference``: an earlier such summary whose yardstick is reported instead of run
    when it was run on the study's states and windows."""
    enable_x64()
    out = Path(out_dir)
    kept = earlier_variants(config, earlier) if earlier else {}
    to_run = {name: overrides for name, overrides in config.study.variants.items()
              if name not in kept}
    if not to_run:
        raise ValueError("every variant of the study is in the earlier summary: nothing to run")
    summary = run_study(config.with_value("study.variants", to_run), out, progress=progress,
                        plots=False)
    summary["variants"] = {name: kept.get(name) or summary["variants"][name]
                           for name in config.study.variants}
    summary["study"]["variants"] = json.loads(json.dumps(config.study.variants))
    summary["config"] = config.to_dict()
    extra = {}
    if reference:
        windows = [list(map(float, w)) for w in config.study.windows]
        earlier_ref = (earlier_reference or {}).get("perfect_model")
        if (earlier_ref and earlier_reference["initial_states"] == summary["initial_states"]
                and earlier_reference["windows"] == windows):
            ref = {"average": earlier_ref["average"], "per_state": earlier_ref["per_state"],
                   "run_s_including_compile": earlier_ref["run_s"]}
        else:
            ref = reference_run(config, summary["initial_states"], out / "reference",
                                reference_settings)
        headline = summary["headline"]
        summary["perfect_model"] = {"name": "perfect model, all inputs free, alpha 0.3",
                                "average": ref["average"], "per_state": ref["per_state"],
                                "run_s": ref["run_s_including_compile"]}
        for variant in summary["variants"].values():
            for seed in variant["seeds"]:
                seed["fraction_of_perfect_model"] = seed["mean"][headline] / ref["average"][headline]
        extra = {"perfect model": ref["average"][headline]}
    write_text_atomic(out / "beyond_steady_study.json", json.dumps(summary, indent=2))
    write_text_atomic(out / "study.md", study_table(summary))
    plot_study(summary, out / "study.png", extra_lines=extra)
    return summary


def read_summary(parser, path: Path | None, flag: str) -> dict | None:
    """The earlier summary at ``path`` (``None``: none); a parser error if it is unreadable."""
    if path is None:
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as err:
        parser.error(f"{flag} {path}: {err}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs" / "beyond_steady.toml"))
    parser.add_argument("--out", default="runs/beyond_steady_study")
    parser.add_argument("--no-reference", action="store_true")
    parser.add_argument("--variants", nargs="+", default=None, metavar="NAME",
                        help="run only these variants (and report those complete in --out)")
    parser.add_argument("--keep-from", type=Path, default=None, metavar="PATH",
                        help="report the variants of this earlier JSON that the config would "
                             "run exactly, instead of running them")
    parser.add_argument("--reference-from", type=Path, default=None, metavar="PATH",
                        help="report the perfect-model yardstick of this earlier JSON, when "
                             "run on the same states and windows, instead of running it")
    parser.add_argument("--artifact", type=Path, default=None,
                        help="also copy the JSON here (docs/results/beyond_steady_study.json)")
    parser.add_argument("--data-seeds", type=int, nargs="+", default=None, metavar="SEED",
                        help="run on these data seeds instead of the config's [study] ones")
    args = parser.parse_args(argv)
    config = load_config(args.config)
    if args.data_seeds:
        try:
            config = config.with_value("study.data_seeds", args.data_seeds)
        except ValueError as err:
            parser.error(f"--data-seeds: {err}")
    study_setups(config)  # every run checked before the first
    earlier, earlier_reference = (read_summary(parser, path, flag) for path, flag in (
        (args.keep_from, "--keep-from"), (args.reference_from, "--reference-from")))
    if args.variants:
        unknown = sorted(set(args.variants) - set(config.study.variants))
        if unknown:
            parser.error(f"--variants: no such variant(s) in [study]: {unknown}")
        done = set(complete_variants(config, args.out))
        done |= set(earlier_variants(config, earlier)) if earlier else set()
        config = config.with_value("study.variants", {
            name: overrides for name, overrides in config.study.variants.items()
            if name in args.variants or name in done})
    run(config, args.out, reference=not args.no_reference, earlier=earlier,
        earlier_reference=earlier_reference)
    if args.artifact is not None:
        shutil.copyfile(Path(args.out) / "beyond_steady_study.json", args.artifact)
        shutil.copyfile(Path(args.out) / "study.png", args.artifact.with_suffix(".png"))


if __name__ == "__main__":
    main()
