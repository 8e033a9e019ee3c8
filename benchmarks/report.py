"""Render the README's tables from the committed JSON artifacts.

Every table of results in the README sits between two markers::

    <!-- report:NAME -->
    ...
    <!-- /report:NAME -->

and is the output of ``SECTIONS[NAME]``, which reads only committed JSON (under
``benchmarks/`` or ``docs/results/``). ``python -m benchmarks.report`` rewrites the README's
sections (and the side-by-side table at the top of ``benchmarks/results.md``); ``--check``
exits with status 1 (and says which section) when a document differs from what the
artifacts render, which a default-suite test also checks.

    python -m benchmarks.report [--check] [--readme README.md]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from benchmarks import reference_docs
from benchmarks.peers import report as peers
from jaxmpc.diagnostics import window_label
from jaxmpc.optimisers import Search
from jaxmpc.tables import build_from_table
from jaxmpc.study_family import family_table
from jaxmpc.study_report import distribution_table, per_seed_table
from jaxmpc.persistence import write_text_atomic

ROOT = Path(__file__).resolve().parent.parent
MARKER = re.compile(r"(<!-- report:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /report:(?P=name) -->)",
                    re.S)


def _load(relative: str) -> dict:
    return json.loads((ROOT / relative).read_text())


def _source(*paths: str, command: str) -> str:
    files = ", ".join(f"`{p}`" for p in paths)
    return f"\n\n(From {files}; `{command}`.)\n"  # a paragraph of its own, after a table too


def _measured(bench: dict, path: str, command: str) -> str:
    """A speed table's last lines: when, on what machine, under what load (the 1-minute
    load average; older artifacts store it alone), from which artifact and command."""
    start, end = (v[0] if isinstance(v, list) else v
                  for v in (bench["load_average"]["start"], bench["load_average"]["end"]))
    return (f"{bench['date']}, {bench['machine']}; load average {start:.2f} at the start, "
            f"{end:.2f} at the end." + _source(path, command=command))


# ---------------------------------------------------------------------------------------------
# Results of the shipped configs (docs/results/configs/<name>.json: their metrics.json).

RESULT_CONFIGS = ("paper_dof2", "paper_dof4", "mlp_dof2", "mlp_wide", "mlp_dof4")


def _describe(metrics: dict) -> str:
    settings = metrics["settings"]
    search, profile = settings["controller"]["search"], settings["controller"]["profile"]
    knots = "{" + ",".join(str(k) for k in profile["knots"]) + "}"
    # The solver's budget in words comes from its registry entry.
    budget = build_from_table(Search, search, "controller.search").budget
    return (f"{settings['surrogate']['kind']}, {knots}, {search['n_starts']} start(s) x "
            f"{budget}")


def results_table() -> str:
    runs = {name: _load(f"docs/results/configs/{name}.json") for name in RESULT_CONFIGS}
    first = runs[RESULT_CONFIGS[0]]
    keys = list(first["average"])[:2]  # [2,10] and [6,10]
    steady = first["references"]["steady_opt"]
    lines = ["| initial state | " + " | ".join(RESULT_CONFIGS) + " |",
             "|---" * (len(RESULT_CONFIGS) + 1) + "|",
             "| surrogate, knots, starts x iterations | "
             + " | ".join(_describe(m) for m in runs.values()) + " |"]
    for i, state in enumerate(first["initial_states"]):
        cells = [" / ".join(f"{m['per_state'][i][k]:.4f}" for k in keys) for m in runs.values()]
        lines.append(f"| ({', '.join(f'{c:g}' for c in state)}) | " + " | ".join(cells) + " |")
    lines.append(f"| **average** (fraction of {steady:g}) | " + " | ".join(
        f"{m['average'][keys[0]]:.4f} / **{m['average'][keys[1]]:.4f}** "
        f"({m['average'][keys[1]] / steady:.3f})" for m in runs.values()) + " |")
    lines.append("| worst state | " + " | ".join(
        f"{m['worst'][keys[0]]:.4f} / {m['worst'][keys[1]]:.4f} "
        f"({m['worst'][keys[1]] / steady:.3f})" for m in runs.values()) + " |")
    lines.append("| test MAE / R² of the fit | " + " | ".join(
        f"{m['surrogate']['test_mae']:.2e} / {m['surrogate']['test_r2']:.4f}"
        for m in runs.values()) + " |")
    lines.append("| mean abs. cost gap (predicted vs realised) | " + " | ".join(
        f"{m['mean_abs_cost_gap']:.4f}" for m in runs.values()) + " |")
    return "\n".join(lines) + _source("docs/results/configs/*.json",
                                      command="python -m benchmarks.configs")


# ---------------------------------------------------------------------------------------------
# The beyond-steady study (docs/results/beyond_steady_study.json).

#: Each study artifact and the command that reproduces it: the study's override file
#: (studies/beyond_steady/, exactly the config the artifact recorded; a test checks it), with
#: the earlier artifacts it reused (--keep-from: variants; --reference-from: the
#: perfect-model yardstick, which examples/beyond_steady.py otherwise computes).
BEYOND_STEADY_STUDY = ("docs/results/beyond_steady_study.json",
    "python examples/beyond_steady.py studies/beyond_steady/beyond_steady.toml --out runs/beyond_steady "
    "--artifact docs/results/beyond_steady_study.json")
ROBUST_STUDY = ("docs/results/beyond_steady_robust_study.json",
    "python examples/beyond_steady.py studies/beyond_steady/beyond_steady_robust.toml --out runs/beyond_steady_robust "
    "--artifact docs/results/beyond_steady_robust_study.json")
WARM_START_STUDY = ("docs/results/beyond_steady_warm_start_study.json",
    "python examples/beyond_steady.py studies/beyond_steady/beyond_steady_warm_start.toml --out runs/beyond_steady_warm_start "
    "--reference-from docs/results/beyond_steady_robust_study.json --artifact docs/results/beyond_steady_warm_start_study.json")
ALIGNED_STUDY = ("docs/results/beyond_steady_aligned_study.json",
    "python examples/beyond_steady.py studies/beyond_steady/beyond_steady_aligned.toml --out runs/beyond_steady_aligned "
    "--keep-from docs/results/beyond_steady_warm_start_study.json --reference-from docs/results/beyond_steady_warm_start_study.json --artifact docs/results/beyond_steady_aligned_study.json")
CONFIRM_STUDY = ("docs/results/beyond_steady_confirm_study.json",
    "python examples/beyond_steady.py studies/beyond_steady/beyond_steady_confirm.toml --out runs/beyond_steady_confirm "
    "--reference-from docs/results/beyond_steady_warm_start_study.json --artifact docs/results/beyond_steady_confirm_study.json")
FROM_CHECKS_STUDY = ("docs/results/beyond_steady_learn_from_checks_study.json",
    "python examples/beyond_steady.py studies/beyond_steady/beyond_steady_learn_from_checks.toml --out runs/beyond_steady_learn_from_checks "
    "--keep-from docs/results/beyond_steady_aligned_study.json --reference-from docs/results/beyond_steady_warm_start_study.json --artifact docs/results/beyond_steady_learn_from_checks_study.json")
FRESH_STUDY = ("docs/results/beyond_steady_learn_from_checks_15_19_study.json",
    "python examples/beyond_steady.py studies/beyond_steady/beyond_steady_learn_from_checks_15_19.toml --out runs/beyond_steady_learn_from_checks_15_19 "
    "--reference-from docs/results/beyond_steady_warm_start_study.json --artifact docs/results/beyond_steady_learn_from_checks_15_19_study.json")
# The same settings under another name in one of the studies.
SAME_SETTING = {"robust, fresh seeds": "robust",
                "learn from checks": "aligned + 7 rounds from the check runs"}
TARGET = 0.093  # the per-seed target for the long-run mean
FLOOR = 0.95  # the floor for every scenario, as a fraction of the steady optimum
MAX_SAMPLES = 100_000  # the budget of plant samples per seed
MARGIN_STUDY = ("docs/results/beyond_steady_switch_margin_study.json",
    "python examples/beyond_steady.py studies/beyond_steady/beyond_steady_switch_margin.toml --out runs/beyond_steady_switch_margin "
    "--reference-from docs/results/beyond_steady_warm_start_study.json --artifact docs/results/beyond_steady_switch_margin_study.json")


#: The shipped setting re-measured under config format 2 (the time-block split).
TIME_BLOCKS_STUDY = ("docs/results/beyond_steady_time_blocks_study.json",
    "python examples/beyond_steady.py studies/beyond_steady/beyond_steady_time_blocks.toml --out runs/beyond_steady_time_blocks "
    "--workers 2 --reference-from docs/results/beyond_steady_warm_start_study.json --artifact docs/results/beyond_steady_time_blocks_study.json")

#: The third plant's shipped config over its study's data seeds and states.
VAN_DE_VUSSE_STUDY = ("docs/results/van_de_vusse_study.json",
    "jaxmpc study studies/van_de_vusse/van_de_vusse.toml --workers 2 --out runs/van_de_vusse_study "
    "--artifact docs/results/van_de_vusse_study.json")

#: The shipped setting since the faster seed (Tsit5, 20-epoch refits, members side by side).
FAST_SEED_STUDY = ("docs/results/beyond_steady_fast_seed_study.json",
    "jaxmpc study studies/beyond_steady/beyond_steady_fast_seed.toml --out runs/beyond_steady_fast_seed "
    "--reference-from docs/results/beyond_steady_warm_start_study.json --artifact docs/results/beyond_steady_fast_seed_study.json")


def split_before_after() -> str:
    """The shipped setting per data seed, before (the shuffled split, format 1) and after
    (the time-block split with fixed test rows): the seeds both studies ran."""
    before, after = _load(MARGIN_STUDY[0]), _load(TIME_BLOCKS_STUDY[0])
    b, a = (next(iter(s["variants"].values())) for s in (before, after))
    headline = after["headline"]
    by_seed = {s["data_seed"]: s for s in b["seeds"]}
    lines = [f"| data seed | before: mean / worst {window_label(headline)} | after: mean / "
             f"worst | change of the mean | after: test MAE | after: rounds kept |",
             "|---|---|---|---|---|---|"]
    changes = []
    for s in a["seeds"]:
        old = by_seed[s["data_seed"]]
        changes.append(s["mean"][headline] - old["mean"][headline])
        lines.append(f"| {s['data_seed']} | {old['mean'][headline]:.4f} / "
                     f"{old['worst'][headline]:.4f} | {s['mean'][headline]:.4f} / "
                     f"{s['worst'][headline]:.4f} | {changes[-1]:+.4f} | "
                     f"{s['test_mae']:.2e} | {sum(r['kept'] for r in s['rounds'])} of "
                     f"{len(s['rounds'])} |")
    seeds = [s["data_seed"] for s in a["seeds"]]
    same = [by_seed[k]["mean"][headline] for k in seeds]
    now = [s["mean"][headline] for s in a["seeds"]]
    lines.append(f"| **seeds {seeds[0]}-{seeds[-1]}** | **{sum(same) / len(same):.4f}** "
                 f"(worst seed {min(same):.4f}) | **{sum(now) / len(now):.4f}** (worst seed "
                 f"{min(now):.4f}) | {sum(changes) / len(changes):+.4f} | | |")
    return "\n".join(lines) + _source(MARGIN_STUDY[0], TIME_BLOCKS_STUDY[0],
                                      command=TIME_BLOCKS_STUDY[1])


def split_configs() -> str:
    """The MLP settings before (the shuffled split, as measured up to 2026-12-18:
    ``docs/results/configs_format1/``) and after (the time-block split)."""
    lines = ["| setting | before: mean y [6, 10] / worst (of steady) | before: test MAE / R2 | "
             "after: mean y [6, 10] / worst | after: test MAE / R2 |", "|---|---|---|---|---|"]
    for name in ("mlp_dof2", "mlp_wide", "mlp_dof4"):
        cells = []
        for folder in ("configs_format1", "configs"):
            m = _load(f"docs/results/{folder}/{name}.json")
            key, ref = list(m["average"])[-1], m["references"]["steady_opt"]
            cells += [f"{m['average'][key]:.4f} ({m['average'][key] / ref:.3f}) / "
                      f"{m['worst'][key]:.4f} ({m['worst'][key] / ref:.3f})",
                      f"{m['surrogate']['test_mae']:.2e} / {m['surrogate']['test_r2']:.3f}"]
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return "\n".join(lines) + _source("docs/results/configs_format1/*.json",
                                      "docs/results/configs/*.json",
                                      command="python -m benchmarks.configs")


def split_leak() -> str:
    """The same record and first fit under each split: how much the shuffled split of
    overlapping windows flatters the test scores."""
    bench = _load("benchmarks/split.json")
    lines = ["| data seed | shuffled windows: test MAE / R2 | time blocks: test MAE / R2 | "
             "MAE ratio | time blocks: train / test windows |", "|---|---|---|---|---|"]
    for r in bench["rows"]:
        sh, tb = r["shuffled_windows"], r["time_blocks"]
        lines.append(f"| {r['data_seed']} | {sh['test_mae']:.2e} / {sh['test_r2']:.3f} | "
                     f"{tb['test_mae']:.2e} / {tb['test_r2']:.3f} | {r['mae_ratio']:.2f}x | "
                     f"{tb['n_train']:,} / {tb['n_test']:,} |")
    ratio = bench["mae_ratio"]
    return ("\n".join(lines) + f"\n\nThe honest test MAE is {ratio['min']:.2f}x-"
            f"{ratio['max']:.2f}x the shuffled one (mean {ratio['mean']:.2f}x) on "
            f"`{bench['config']}`'s first fit. "
            + _measured(bench, "benchmarks/split.json", bench["command"]))


def study_distribution(artifact=BEYOND_STEADY_STUDY) -> str:
    path, command = artifact
    return distribution_table(_load(path)) + _source(path, command=command)


def _comparable(studies: list, caller: str) -> tuple[str, float]:
    """The headline and steady optimum of studies run on the same states with the same
    headline (what pooling their seeds needs); a ``ValueError`` naming ``caller`` if not."""
    first = studies[0]
    if any(s["initial_states"] != first["initial_states"] or s["headline"] != first["headline"]
           for s in studies):
        raise ValueError(f"{caller}: the studies differ in states or headline")
    return first["headline"], first["references"]["steady_opt"]


def studies_pooled(*artifacts) -> str:
    """The settings run in every one of the given studies (on disjoint data seeds, the same
    states and windows), over all their seeds together: how many seeds reach the per-seed
    target, the mean, worst and best seed, the worst scenario, the collapsed ones."""
    studies = [_load(path) for path, _ in artifacts]
    headline, steady = _comparable(studies, "studies_pooled")
    named = [{SAME_SETTING.get(name, name): v for name, v in s["variants"].items()}
             for s in studies]
    seeds = [seed for s in studies for seed in s["study"]["data_seeds"]]
    lines = [f"| variant | seeds at or above {TARGET} | mean y {window_label(headline)} over "
             f"seeds (of {steady:g}) | worst seed | best seed | worst scenario | scenarios "
             f"below {FLOOR} x steady | collapsed | plant samples / seed |",
             "|---" * 9 + "|"]
    for name in (n for n in named[0] if all(n in v for v in named)):
        runs = [seed for v in named for seed in v[name]["seeds"]]
        means = [run["mean"][headline] for run in runs]
        scenarios = [x for run in runs for x in run["per_state"]]
        worst = min(scenarios)
        lines.append(
            f"| {name} | {sum(m >= TARGET for m in means)} of {len(means)} | "
            f"**{sum(means) / len(means):.4f}** | {min(means):.4f} | {max(means):.4f} | "
            f"{worst:.4f} ({worst / steady:.2f}) | "
            f"{sum(x < FLOOR * steady for x in scenarios)} | "
            f"{sum(v[name]['n_collapsed'] for v in named)} | "
            f"{max(v[name]['max_plant_samples'] for v in named):,} |")
    return ("\n".join(lines)
            + f"\n\nData seeds {', '.join(map(str, seeds))} x {studies[0]['n_states']} initial "
              f"states; seeds at or above {TARGET}: a seed's mean over its states."
            + _source(*(path for path, _ in artifacts),
                      command="; ".join(command for _, command in artifacts)))


def targets_by_seed_set(settings: dict, seed_sets) -> str:
    """Each setting on each set of data seeds against every target of the issue: each seed's
    mean at or above :data:`TARGET`, no scenario below :data:`FLOOR` x the steady optimum,
    none collapsed, at most :data:`MAX_SAMPLES` plant samples per seed.

    ``settings``: ``{label: [(artifact, variant name), ...]}``, the studies that hold the
    setting's seeds (the same states and headline in all); ``seed_sets``: tuples of data
    seeds, one row each per setting (none where the setting ran on none of them). A set
    that a setting's studies hold in part, or a seed held twice, is a ``ValueError``."""
    studies = {path: _load(path) for runs in settings.values() for (path, _), _ in runs}
    first = next(iter(studies.values()))
    headline, steady = _comparable(list(studies.values()), "targets_by_seed_set")
    lines = [f"| setting | data seeds | mean y {window_label(headline)} per seed | seeds at or "
             f"above {TARGET} | worst scenario (of {steady:g}) | scenarios below {FLOOR} x "
             f"steady | collapsed | plant samples / seed | every target |",
             "|---" * 9 + "|"]
    for label, runs in settings.items():
        by_seed = {}
        for (path, _), variant in runs:
            for run in studies[path]["variants"][variant]["seeds"]:
                if run["data_seed"] in by_seed:
                    raise ValueError(f"{label}: data seed {run['data_seed']} held twice")
                by_seed[run["data_seed"]] = run
        for seeds in seed_sets:
            missing = [seed for seed in seeds if seed not in by_seed]
            if len(missing) == len(seeds):
                continue  # a set the setting was not run on
            if missing:
                raise ValueError(f"{label}: no run of data seed(s) {missing}")
            chosen = [by_seed[seed] for seed in seeds]
            means = [run["mean"][headline] for run in chosen]
            scenarios = [x for run in chosen for x in run["per_state"]]
            below = sum(x < FLOOR * steady for x in scenarios)
            collapsed = sum(run["n_collapsed"] for run in chosen)
            samples = max(run["plant_samples"] for run in chosen)
            met = (all(m >= TARGET for m in means) and not below and not collapsed
                   and samples <= MAX_SAMPLES)
            lines.append(
                f"| {label} | {seeds[0]}–{seeds[-1]} | {', '.join(f'{m:.4f}' for m in means)} "
                f"| {sum(m >= TARGET for m in means)} of {len(means)} | "
                f"{min(scenarios):.4f} ({min(scenarios) / steady:.2f}) | {below} | {collapsed} "
                f"| {samples:,} | {'**yes**' if met else 'no'} |")
    artifacts = list(dict.fromkeys(a for runs in settings.values() for a, _ in runs))
    return ("\n".join(lines)
            + f"\n\n{first['n_states']} initial states per seed; every target: every seed at "
              f"or above {TARGET}, no scenario below {FLOOR} x the steady optimum, none "
              f"collapsed, at most {MAX_SAMPLES:,} plant samples per seed."
            + _source(*(path for path, _ in artifacts),
                      command="; ".join(command for _, command in artifacts)))


#: mlp_wide as shipped against deploy = "all_rows" with early stopping by time (issue 39).
MLP_WIDE_DEPLOY = ("docs/results/mlp_wide_deploy_study.json",
                   "jaxmpc study studies/honest_fit/mlp_wide_deploy.toml --out "
                   "runs/mlp_wide_deploy --artifact docs/results/mlp_wide_deploy_study.json")


#: The confirmation of deploy = "all_rows" within the plant budget on unchosen seeds.
DEPLOY_CONFIRM = ("docs/results/beyond_steady_deploy_confirm_study.json",
                  "jaxmpc study studies/beyond_steady/beyond_steady_deploy_confirm.toml --out "
                  "runs/beyond_steady_deploy_confirm --artifact "
                  "docs/results/beyond_steady_deploy_confirm_study.json")


def deploy_beside_shipped(deployed: tuple, shipped: tuple, shipped_variant: str) -> str:
    """Per data seed of the ``deployed`` study: the shipped setting's mean and worst state
    (from the ``shipped`` study, the same states and windows) beside the deployed variant's,
    with the scenarios below the steady optimum and the plant samples."""
    (path, command), (shipped_path, _) = deployed, shipped
    new, old = _load(path), _load(shipped_path)
    headline, steady = _comparable([new, old], "deploy_beside_shipped")
    (variant, runs), = new["variants"].items()
    before = {s["data_seed"]: s for s in old["variants"][shipped_variant]["seeds"]}
    lines = [f"| data seed | shipped: mean / worst {window_label(headline)} | below steady | "
             f"{variant}: mean / worst | below steady | plant samples |",
             "|---|---|---|---|---|---|"]
    for seed in runs["seeds"]:
        then = before[seed["data_seed"]]
        cells = []
        for run in (then, seed):
            below = sum(v < steady for v in run["per_state"])
            cells.append(f"{run['mean'][headline]:.4f} / {run['worst'][headline]:.4f} | "
                         f"{below} of {len(run['per_state'])}")
        lines.append(f"| {seed['data_seed']} | {cells[0]} | {cells[1]} | "
                     f"{seed['plant_samples']:,} |")
    return "\n".join(lines) + _source(path, shipped_path, command=command)


def study_per_seed(artifact=BEYOND_STEADY_STUDY) -> str:
    path, command = artifact
    return per_seed_table(_load(path)) + _source(path, command=command)


# ---------------------------------------------------------------------------------------------
# The chemostat (examples/chemostat.py: docs/results/chemostat_<case>.json).

def chemostat_table() -> str:
    lines = ["| case | mean value over the window, closed loop (data) | worst state | best "
             "constant input (grid search, true plant) | its value | ratio | ratio under the "
             "shuffled split (before 2026-12-18) | mean bound violation (loop / constant) |",
             "|---|---|---|---|---|---|---|---|"]
    for case in ("siso", "mimo"):
        s = _load(f"docs/results/chemostat_{case}.json")
        before = _load(f"docs/results/configs_format1/chemostat_{case}.json")
        violation = sum(s["closed_loop_violation"]) / len(s["closed_loop_violation"])
        u = ", ".join(f"{c:.3f}" for c in s["best_constant_input"])
        lines.append(
            f"| {s['config']['name']} [{s['window'][0]:g}, {s['window'][1]:g}] | "
            f"{s['closed_loop_mean_value']:.4f} | {s['closed_loop_worst_value']:.4f} | ({u}) | "
            f"{s['best_constant_value']:.4f} | **{s['ratio_to_best_constant']:.4f}** | "
            f"{before['ratio_to_best_constant']:.4f} | "
            f"{violation:.4f} / {s['best_constant_violation']:.4f} |")
    return "\n".join(lines) + _source("docs/results/chemostat_siso.json",
                                      "docs/results/chemostat_mimo.json",
                                      "docs/results/configs_format1/chemostat_*.json",
                                      command="python examples/chemostat.py")


# ---------------------------------------------------------------------------------------------
# Speed (benchmarks/results.json from `python -m benchmarks`; benchmarks/baseline.json).

def _results_tables(*sections: str, command: str) -> str:
    from benchmarks.suite import TABLES

    bench = _load("benchmarks/results.json")
    lines = [line for section in sections for line in TABLES[section][1](bench)]
    return "\n".join(lines).rstrip() + (f"\n\n({bench['date']}, {bench['machine']}; "
                                         f"`benchmarks/results.json`, `{command}`.)\n")


def speed_closed_loop_scaling() -> str:
    return _results_tables("states", command="python -m benchmarks")


def speed_horizon() -> str:
    return _results_tables("horizon", command="python -m benchmarks --only horizon")


def speed_evaluation() -> str:
    return _results_tables("evaluation", "decision",
                           command="python -m benchmarks --only evaluation decision")


def _num(value: float) -> str:
    """Three significant digits, thousands separated: 0.317, 1.41, 862, 7,201."""
    return f"{value:,.0f}" if abs(value) >= 100 else f"{value:.3g}"


def _median_range(values, scale=1.0) -> str:
    values = sorted(v * scale for v in values)
    mid = values[len(values) // 2] if len(values) % 2 else 0.5 * (
        values[len(values) // 2 - 1] + values[len(values) // 2])
    return f"{_num(mid)} ({_num(values[0])}–{_num(values[-1])})"


def speed_baseline() -> str:
    base = _load("benchmarks/baseline.json")
    lines = ["| setting | surrogate (both stacks) | stack | ms / decision, wall: median "
             "(range) | ms / decision, process CPU | evals / decision | us / evaluation "
             "(wall) | 9 x 400 decisions (s, from the median) | speed-up (medians) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in base["rows"]:
        for stack in ("baseline", "jaxmpc"):
            r = row[stack]
            speed = f"**{row['speedup_wall']:,.0f}x**" if stack == "jaxmpc" else ""
            lines.append(
                f"| {row['setting']} | {row['surrogate']} | {r['label']} | "
                f"{_median_range(r['wall_s_per_decision'], 1e3)} | "
                f"{_median_range(r['cpu_s_per_decision'], 1e3)} | "
                f"{r['evals_per_decision']:.0f} | "
                f"{_median_range(r['wall_s_per_decision'], 1e6 / r['evals_per_decision'])} | "
                f"{r['study_s_median']:,.1f} | {speed} |")
    return ("\n".join(lines)
            + f"\n\n{base['date']}, {base['machine']}; {base['rounds']} alternated rounds; "
              f"load average {base['load_start'][0]:.2f} at the start, "
              f"{base['load_end'][0]:.2f} at the end."
            + _source("benchmarks/baseline.json", command="python -m benchmarks.baseline"))


def default_knots() -> str:
    """The default knots (the ramp) against the paper's {0, 10} on both example plants,
    each over 3 data seeds (the configs' own [study])."""
    lines = ["| plant (score, window) | knots | mean over seeds | worst seed | best seed | "
             "worst scenario |", "|---|---|---|---|---|---|"]
    for path in ("docs/results/default_knots_cstr.json", "docs/results/default_knots_chemostat.json"):
        study = _load(path)
        what = "mean y" if study["study"]["metric"] == "mean_y" else "productivity D X"
        for name, v in study["variants"].items():
            o = v["over_seeds"][study["headline"]]
            lines.append(f"| {study['plant']} ({what}, {window_label(study['headline'])}) | {name} | "
                         f"**{o['mean']:.4f}** | {o['worst']:.4f} | {o['best']:.4f} | "
                         f"{v['worst_scenario']:.4f} |")
    # Measured before config format 2: the chemostat's study under the shuffled split.
    return "\n".join(lines) + ("\n\nBoth studies ran before the time-block split (config "
                              "format 1: the shuffled split for both plants)."
                              + _source("docs/results/default_knots_cstr.json",
                                      "docs/results/default_knots_chemostat.json",
                                      command="jaxmpc study configs/paper_dof2.toml; jaxmpc "
                                              "study configs/chemostat.toml"))



# ---------------------------------------------------------------------------------------------
# Where the time goes, and scale (benchmarks/profile.json, scale.json, latency.json).

PROFILE_PARTS = ("surrogate evaluations", "plant", "search bookkeeping", "features",
                 "diagnostics", "host transfers", "loop machinery")


def speed_profile() -> str:
    bench = _load("benchmarks/profile.json")
    names = {"kvaerno5": "before (Kvaerno5)", "auto": "after (`auto`: Tsit5)"}
    lines = ["| path | variant | total (s) | " + " | ".join(PROFILE_PARTS) + " |",
             "|---|---|---|" + "---|" * len(PROFILE_PARTS)]
    for r in bench["rows"]:
        parts = " | ".join(f"{r['parts_s'][p]:.2f} ({100 * r['parts_share'][p]:.0f} %)"
                           for p in PROFILE_PARTS)
        lines.append(f"| {r['path']} ({r['config']}) | {names.get(r['variant_name'], r['variant_name'])}"
                     f" | {r['total_s']:.2f} | {parts} |")
    first = bench["rows"][0]
    return "\n".join(lines) + (
        f"\n\n{first['states']} states x {first['samples']} samples ({first['decisions_per_state']}"
        f" decisions each), one JAX device; seconds (share of the total). "
        + _measured(bench, "benchmarks/profile.json", "python -m benchmarks.profile"))


def speed_scale() -> str:
    bench = _load("benchmarks/scale.json")
    lines = ["| path | states | before: Kvaerno5, 1 device, old walk (s) | after, old walk (s) "
             "| after: `auto`, one device per core, new walk (s) | speed-up | of it, the walk "
             "| compile, after (s) | mean y [6, 10], before / after | "
             "largest change of a state's mean y |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in bench["rows"]:
        after, before = r["cases"]["after"], r["cases"].get("before")
        old_walk = r["cases"].get("old walk")
        cells = [f"{r['path']} ({r['config']})", f"{r['states']:,}",
                 f"{before['run_s']:.1f}" if before else "(not run)",
                 (f"{old_walk['run_s']:.1f}" + ("" if r["walk_same_y"] else " (other y!)"))
                 if old_walk else "",
                 f"{after['run_s']:.1f} ({after['devices']} devices, {after['integrator']})",
                 f"{r['speedup']:.2f}x" if before else "",
                 f"{r['walk_speedup']:.2f}x" if old_walk else "", f"{after['compile_s']:.1f}",
                 (f"{r['mean_y_late']['before']:.4f} / {r['mean_y_late']['after']:.4f}"
                  if before else ""),
                 f"{r['max_abs_change_mean_y_late']:.1e}" if before else ""]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + (
        f"\n\n500 samples per state, chunks of {bench['rows'][0]['chunk']} scenarios, the same "
        f"fitted controller, states, warm-ups and keys in every column; the walk matters on "
        f"the forest path only (its old-walk case has the after plant and devices). "
        + _measured(bench, "benchmarks/scale.json", "python -m benchmarks.scale"))


def speed_latency() -> str:
    bench = _load("benchmarks/latency.json")
    lines = ["| mode | pinned | p50 (ms) | p95 (ms) | p99 (ms) | decisions |",
             "|---|---|---|---|---|---|"]
    for r in bench["rows"]:
        lines.append(f"| {r['mode']} | {r['pinned']} | {r['p50_ms']:.3f} | {r['p95_ms']:.3f} | "
                     f"{r['p99_ms']:.3f} | {r['n']:,} |")
    return "\n".join(lines) + (
        f"\n\nSetting {bench['setting']}, {bench['evals_per_decision']} evaluations per "
        f"decision; one `LiveController` call per decision on windows of the learning record; "
        f"the modes alternate in {bench['rounds']} rounds. "
        + _measured(bench, "benchmarks/latency.json", "python -m benchmarks.latency"))

def _dotted(table: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(_dotted(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def study_lineage() -> str:
    """The steps of the beyond-steady investigation: each override file, its base, the keys it
    changes (its study aside), and its artifact's seeds and variants."""
    import tomllib

    folder = ROOT / "studies" / "beyond_steady"
    lines = ["| step (override file) | base | what it changes | its study: data seeds, variants |",
             "|---|---|---|---|"]
    for stem in LINEAGE:
        table = tomllib.loads((folder / f"{stem}.toml").read_text())
        base = table.get("base")
        changes = {k: v for k, v in _dotted(table).items()
                   if not k.startswith("study.") and k not in ("base", "name")}
        study = _load(f"docs/results/{stem}_study.json")["study"]
        seeds = study["data_seeds"]
        # The root stands alone: a whole config, not a change.
        said = ("(a whole config: the setting as first measured)" if base is None else
                "; ".join(f"`{k} = {json.dumps(v)}`" for k, v in changes.items())
                or "(its study)")
        lines.append(f"| `{stem}.toml` | {f'`{base}`' if base else '-'} | {said} | "
                     f"{seeds[0]}-{seeds[-1]}; "
                     + ", ".join(study["variants"]) + " |")
    return "\n".join(lines) + _source("studies/beyond_steady/*.toml", command="cat")


#: The investigation's steps, in the order they were taken.
LINEAGE = ("beyond_steady", "beyond_steady_robust", "beyond_steady_warm_start",
           "beyond_steady_aligned", "beyond_steady_confirm", "beyond_steady_learn_from_checks",
           "beyond_steady_learn_from_checks_15_19", "beyond_steady_switch_margin")


def speed_defaults() -> str:
    bench = _load("benchmarks/defaults.json")
    lines = ["| defaults | closed loop (s), each round | compile (s) | whole `jaxmpc run` (s) | "
             "average mean y [6, 10] | rounds reproduce |", "|---|---|---|---|---|---|"]
    labels = {"old": "old: one JAX device, one program over the batch",
              "new": "new: one device per core, waves of one shape"}
    for side in ("old", "new"):
        r = bench[side]
        lines.append(f"| {labels[side]} | {', '.join(f'{v:.1f}' for v in r['closed_loop_s'])} | "
                     f"{', '.join(f'{v:.1f}' for v in r['compile_s'])} | "
                     f"{', '.join(f'{v:.0f}' for v in r['process_s'])} | "
                     f"{r['average_mean_y_6_10']:.5f} | {'yes' if r['rounds_reproduce'] else 'no'} |")
    return "\n".join(lines) + (
        f"\n\n`mlp_dof2` as shipped with {bench['states']:,} random initial states, each run "
        f"a fresh process, old and new alternated in {bench['rounds']} rounds: the closed loop "
        f"is {bench['speedup_closed_loop_median']:.2f}x faster (medians). The old and new "
        f"runs differ in {bench['states_changed']:,} of the states, by at most "
        f"{bench['largest_change_of_a_state_mean_y_6_10']:.3f} in a state's mean y. "
        + _measured(bench, "benchmarks/defaults.json", bench["command"]))


def speed_seed() -> str:
    bench = _load("benchmarks/seed.json")
    names = ["excitation_s", "first_fit_s", "refits_s", "check_runs_s", "final_closed_loop_s",
             "whole_process_s"]
    lines = ["| side | " + " | ".join(n.removesuffix("_s").replace("_", " ") + " (s)"
                                    for n in names) + " | seed's mean y [10, 30] |",
             "|---" * (len(names) + 2) + "|"]
    changes = ", ".join(f"`{k} = {v}`" for k, v in bench["after_changes"].items())
    labels = {side: f"{side}: the code and `{bench['config']}` of "
                    f"`{bench.get(side + '_commit', 'unknown')[:8]}`"
              for side in ("before", "after")}
    if changes:
        labels["after"] += ", " + changes
    rounds = len(bench["before"]["phases"])

    def cell(phases, name):  # the median over the rounds, with the range when several
        values = [p[name] for p in phases]
        return f"{values[0]:.0f}" if rounds == 1 else _median_range(values)

    for side in ("before", "after"):
        lines.append(f"| {labels[side]} | "
                     + " | ".join(cell(bench[side]["phases"], n) for n in names)
                     + f" | {bench[side]['figures']['mean']:.4f} |")
    return "\n".join(lines) + (
        f"\n\nOne data seed ({bench['seed']}) of `{bench['config']}`: 29 states x 30 time "
        f"units, 7 guarded rounds; each side a fresh process, alternated, {rounds} round(s) "
        f"(medians, ranges in brackets; the figures are the same in every round). "
        f"{bench['speedup_median']:.2f}x faster; the largest change of a state's long-run "
        f"mean y is {bench['largest_change_of_a_state']:.4f}, the seed's mean moves by "
        f"{bench['change_of_the_seed_mean']:+.4f}. "
        + _measured(bench, "benchmarks/seed.json", bench["command"]))


FAMILY_STUDIES = {
    "choosing": ("docs/results/chemostat_family_choosing.json",
                 "studies/plant_family/chemostat_choosing.toml"),
    "held-out": ("docs/results/chemostat_family_held_out.json",
                 "studies/plant_family/chemostat_held_out.toml"),
}


def family_study(which: str) -> str:
    """The per-member and over-the-family table of one plant-family study artifact."""
    artifact, study_file = FAMILY_STUDIES[which]
    name = Path(artifact).stem
    return family_table(_load(artifact)) + _source(
        artifact, command=f"jaxmpc study {study_file} --workers 2 --out runs/{name} "
                          f"--artifact {artifact}")


def speed_study_workers() -> str:
    bench = _load("benchmarks/study_workers.json")
    lines = ["| workers | study wall time (s) | per run (s) |", "|---|---|---|"]
    for workers, wall in bench["wall_s"].items():
        lines.append(f"| {workers} | {wall:.0f} | {bench['seconds_per_run'][workers]:.0f} |")
    against = bench.get("against_before")
    text = (f"\n\nA {len(bench['seeds'])}-seed study of `{bench['config']}` (data seeds "
            f"{bench['seeds']}, {bench['runs']} runs) on local Dask worker processes, from an "
            f"empty folder each time. The per-seed figures are "
            f"{'bit for bit equal' if bench['bit_for_bit_equal'] else 'NOT equal'} between "
            f"the worker counts.")
    if against:
        over = against["over_seeds"]
        text += (f" Against the same seeds of `{bench['before_artifact']}` (the setting "
                 f"before): mean over the seeds {over['before_mean']:.4f} -> "
                 f"{over['after_mean']:.4f}, worst seed {over['before_worst_seed']:.4f} -> "
                 f"{over['after_worst_seed']:.4f}; the largest change of one seed's mean is "
                 f"{over['largest_seed_mean_change']:.4f}.")
    return "\n".join(lines) + text + " " + _measured(bench, "benchmarks/study_workers.json",
                                                      bench["command"])


def speed_walk() -> str:
    bench = _load("benchmarks/walk.json")
    lines = ["| forest walk | one decision (ms), median [range] | batched, per row (us) | "
             "ns per node visit | levels walked per row | closed loop, "
             f"{bench['closed_loop_states']} states x 500 samples (s) | same leaves |",
             "|---|---|---|---|---|---|---|"]
    for r in bench["rows"]:
        d, b, c = r["decision_ms"], r["batch_per_row_us"], r["closed_loop_s"]
        lines.append(f"| {r['walk']} | {d['median']:.3f} [{d['min']:.3f}, {d['max']:.3f}] | "
                     f"{b['median']:.2f} | {r['ns_per_node_visit']:.2f} | "
                     f"{r['levels_walked_per_row']} | {c['median']:.2f} [{c['min']:.2f}, "
                     f"{c['max']:.2f}] | {'yes' if r['same_as_node_indexed'] else 'no'} |")
    return "\n".join(lines) + (
        f"\n\nSetting {bench['setting']}; {bench['decisions']} decisions and a batch of "
        f"{bench['batch_rows']} decision rows per walk and round, the walks alternated in "
        f"{bench['rounds']} rounds, the process pinned to core {bench['pinned_core']}; a row's "
        f"own path is {bench['mean_path_levels']:.1f} levels on average. "
        + _measured(bench, "benchmarks/walk.json",
                    "python -m benchmarks.walk (retired; git show 901552b^:benchmarks/walk.py)"))


# ---------------------------------------------------------------------------------------------
# The front page: one row per headline, each from its artifact, linking to its docs page.

def family_headline() -> tuple[str, str, str]:
    """The front page's row of the plant family: choosing and held-out members."""
    overs = {which: next(iter(_load(artifact)["family"]["summary"].values()))["over_family"]
             for which, (artifact, _) in FAMILY_STUDIES.items()}
    choosing, held_out = overs["choosing"], overs["held-out"]
    return (f"The chemostat's shipped settings on chemostats nobody tuned: "
            f"{choosing['n_members']} choosing + {held_out['n_members']} held-out members "
            f"x 3 data seeds",
            f"{choosing['mean']:.3f} / {held_out['mean']:.3f} of each member's best constant "
            f"input (worst member "
            f"{min(choosing['worst_member_mean'], held_out['worst_member_mean']):.3f}, "
            f"worst run {min(choosing['worst_run'], held_out['worst_run']):.3f}, "
            f"{choosing['runs_below_0.95'] + held_out['runs_below_0.95']} runs below 0.95)",
            "docs/studies/plant-family.md")


def headline_table(pages: str = "docs/") -> str:
    """The front page's table; ``pages``: the path from the document to the docs' pages."""
    paper = {n: _load(f"docs/results/configs/{n}.json") for n in ("paper_dof2", "paper_dof4")}
    wide = _load("docs/results/configs/mlp_wide.json")
    late = list(paper["paper_dof2"]["average"])[1]
    steady = paper["paper_dof2"]["references"]["steady_opt"]
    margin = _load(FAST_SEED_STUDY[0])  # the shipped setting, as it now learns
    variant = next(iter(margin["variants"].values()))
    headline = margin["headline"]
    over = variant["over_seeds"][headline]
    of_perfect = [s["fraction_of_perfect_model"] for s in variant["seeds"]]
    speed = [r["speedup_wall"] for r in _load("benchmarks/baseline.json")["rows"]
             if r["surrogate"].startswith("forest")]
    latency = {r["mode"]: r for r in _load("benchmarks/latency.json")["rows"]}["isolated"]
    scale_bench = _load("benchmarks/scale.json")
    scale = max(scale_bench["rows"], key=lambda r: r["states"])
    fraction = " / ".join(f"{paper[n]['fraction_of']['steady_opt'][late]:.3f}" for n in paper)
    rows = [
        ("Paper parity: the paper's forest + Torczon, its settings A / B",
         f"mean y {window_label(late)} at {fraction} of the steady optimum {steady:.4f}",
         "docs/results.md"),
        ("The smooth path: an MLP ensemble, many vmapped starts + gradient",
         f"{wide['fraction_of']['steady_opt'][late]:.3f} of the steady optimum with the "
         f"paper's two knots", "docs/results.md"),
        (f"Beyond the steady optimum (`configs/beyond_steady.toml`), "
         f"{len(variant['seeds'])} data seeds ({variant['seeds'][0]['data_seed']}-"
         f"{variant['seeds'][-1]['data_seed']}) x {margin['n_states']} initial states",
         f"long-run mean y {window_label(headline)} {over['mean']:.4f} over the seeds (worst "
         f"seed {over['worst']:.4f}, spread {over['spread']:.4f}); worst scenario "
         f"{variant['worst_scenario']:.4f} ({variant['worst_scenario'] / steady:.2f} x "
         f"steady); {variant['n_collapsed']} collapsed; "
         f"{min(of_perfect):.3f}-{max(of_perfect):.3f} of the perfect-model controller; "
         f"{variant['max_plant_samples']:,} plant samples", "docs/studies/beyond-steady.md"),
        family_headline(),
        *(peers.headline(plant) for plant in peers.PLANTS
          if (ROOT / peers.PLANTS[plant][0]).exists()),
        ("Speed-up over the paper's stack, same forest and decisions",
         f"{min(speed):,.0f}x-{max(speed):,.0f}x per decision (medians)", "docs/benchmarks.md"),
        ("One decision, isolated worker (`LiveController`)",
         f"{latency['p50_ms']:.2f} ms median, {latency['p99_ms']:.2f} ms p99",
         "docs/benchmarks.md"),
        ("Many scenarios in one batched, sharded run",
         f"{scale['states']:,} closed loops ({scale['path']}) in "
         f"{scale['cases']['after']['run_s']:,.0f} s ({scale_bench['machine'].split(',')[1].strip()})",
         "docs/benchmarks.md"),
    ]
    lines = ["| result | measured | page |", "|---|---|---|"]
    lines += [f"| {what} | {value} | [{Path(page).stem}]({pages}{page.removeprefix('docs/')}) |"
              for what, value, page in rows]
    return "\n".join(lines) + "\n\n(From the JSON artifacts each page names; `python -m benchmarks.report`.)\n"


def suite_durations() -> str:
    suites = _load("docs/results/test_suites.json")

    def minutes(values):
        low, high = round(min(values) / 60), round(max(values) / 60)
        return f"{low} minutes" if low == high else f"{low}-{high} minutes"

    return (f"The default suite takes about {minutes(suites['default_s'])} on two cores, the "
            f"slow suite (`-m slow`: the headline checks) about {minutes(suites['slow_s'])} "
            f"(`docs/results/test_suites.json`).\n")


SECTIONS = {
    "headline": headline_table,
    "headline-docs": lambda: headline_table(pages=""),
    "config-reference": reference_docs.config_reference,
    "cli-reference": reference_docs.cli_reference,
    "suite-durations": suite_durations,
    "default-knots": default_knots,
    "results": results_table,
    "study-distribution": study_distribution,
    "study-per-seed": study_per_seed,
    "robust-distribution": lambda: study_distribution(ROBUST_STUDY),
    "robust-per-seed": lambda: study_per_seed(ROBUST_STUDY),
    "warm-start-distribution": lambda: study_distribution(WARM_START_STUDY),
    "warm-start-per-seed": lambda: study_per_seed(WARM_START_STUDY),
    "aligned-distribution": lambda: study_distribution(ALIGNED_STUDY),
    "aligned-per-seed": lambda: study_per_seed(ALIGNED_STUDY),
    "confirm-distribution": lambda: study_distribution(CONFIRM_STUDY),
    "confirm-per-seed": lambda: study_per_seed(CONFIRM_STUDY),
    "from-checks-distribution": lambda: study_distribution(FROM_CHECKS_STUDY),
    "from-checks-per-seed": lambda: study_per_seed(FROM_CHECKS_STUDY),
    "ten-seeds": lambda: studies_pooled(FROM_CHECKS_STUDY, CONFIRM_STUDY),
    "fresh-15-19-distribution": lambda: study_distribution(FRESH_STUDY),
    "fresh-15-19-per-seed": lambda: study_per_seed(FRESH_STUDY),
    "fifteen-seeds": lambda: studies_pooled(FROM_CHECKS_STUDY, CONFIRM_STUDY, FRESH_STUDY),
    "margin-distribution": lambda: study_distribution(MARGIN_STUDY),
    "targets-by-seed-set": lambda: targets_by_seed_set(
        {"learn from checks": [(FROM_CHECKS_STUDY, "aligned + 7 rounds from the check runs"),
                               (CONFIRM_STUDY, "aligned + 7 rounds from the check runs"),
                               (FRESH_STUDY, "learn from checks")],
         "+ a random restart": [
             (FROM_CHECKS_STUDY, "aligned + 7 rounds from the check runs + a random restart"),
             (CONFIRM_STUDY, "aligned + 7 rounds from the check runs + a random restart")],
         "+ a restart with a switch margin of 0.01": [
             (MARGIN_STUDY, "learn from checks + a restart with a switch margin")]},
        [(5, 6, 7, 8, 9), (10, 11, 12, 13, 14), (15, 16, 17, 18, 19)]),
    "chemostat": chemostat_table,
    "speed-evaluation": speed_evaluation,
    "speed-baseline": speed_baseline,
    "speed-scaling": speed_closed_loop_scaling,
    "speed-horizon": speed_horizon,
    "speed-profile": speed_profile,
    "speed-scale": speed_scale,
    "speed-latency": speed_latency,
    "speed-walk": speed_walk,
    "speed-defaults": speed_defaults,
    "study-lineage": study_lineage,
    "speed-seed": speed_seed,
    "speed-study-workers": speed_study_workers,
    "split-before-after": split_before_after,
    "split-leak": split_leak,
    "split-configs": split_configs,
    "time-blocks-distribution": lambda: study_distribution(TIME_BLOCKS_STUDY),
    "fast-seed-distribution": lambda: study_distribution(FAST_SEED_STUDY),
    "fast-seed-per-seed": lambda: study_per_seed(FAST_SEED_STUDY),
    "family-choosing": lambda: family_study("choosing"),
    "family-held-out": lambda: family_study("held-out"),
    "van-de-vusse-distribution": lambda: study_distribution(VAN_DE_VUSSE_STUDY),
    "van-de-vusse-per-seed": lambda: study_per_seed(VAN_DE_VUSSE_STUDY),
    "peers-cstr": lambda: peers.main_budget_table("cstr"),
    "peers-budgets-cstr": lambda: peers.budgets_table("cstr"),
    "peers-chemostat": lambda: peers.main_budget_table("chemostat"),
    "peers-budgets-chemostat": lambda: peers.budgets_table("chemostat"),
    "peers-methods-chemostat": lambda: peers.methods_rematch("chemostat"),
    "honest-fit-beyond-steady": lambda: deploy_beside_shipped((
        "docs/results/beyond_steady_deploy_study.json",
        "jaxmpc study studies/beyond_steady/beyond_steady_deploy.toml --out "
        "runs/beyond_steady_deploy --artifact docs/results/beyond_steady_deploy_study.json"),
        FAST_SEED_STUDY, "fast seed"),
    "honest-fit-beyond-steady-budget": lambda: deploy_beside_shipped((
        "docs/results/beyond_steady_deploy_unjudged_study.json",
        "jaxmpc study studies/beyond_steady/beyond_steady_deploy_unjudged.toml --out "
        "runs/beyond_steady_deploy_unjudged --artifact "
        "docs/results/beyond_steady_deploy_unjudged_study.json"), FAST_SEED_STUDY,
        "fast seed"),
    "honest-fit-confirm": lambda: (
        distribution_table(_load(DEPLOY_CONFIRM[0])) + "\n\n"
        + per_seed_table(_load(DEPLOY_CONFIRM[0])) + _source(*DEPLOY_CONFIRM[:1],
                                                            command=DEPLOY_CONFIRM[1])),
    "honest-fit-mlp-wide": lambda: (
        distribution_table(_load(MLP_WIDE_DEPLOY[0])) + "\n\n"
        + per_seed_table(_load(MLP_WIDE_DEPLOY[0])) + _source(*MLP_WIDE_DEPLOY[:1],
                                                             command=MLP_WIDE_DEPLOY[1])),
    "peers-methods-chemostat-distribution": lambda: study_distribution((
        peers.REMATCH["chemostat"][0], peers.REMATCH["chemostat"][1])),
    "peers-prediction-cstr": lambda: peers.prediction_table("cstr"),
}


def render(text: str) -> str:
    """``text`` with every marked section replaced by what its artifacts render; a marker
    with no renderer is a ``ValueError``."""
    def replace(match):
        name = match["name"]
        if name not in SECTIONS:
            raise ValueError(f"section {name!r} has no renderer in benchmarks.report "
                             f"(known: {sorted(SECTIONS)})")
        return match[1] + SECTIONS[name]().rstrip("\n") + "\n" + match[4]
    return MARKER.sub(replace, text)


def differing_sections(text: str) -> list[str]:
    """The names of the marked sections whose text differs from the rendered one."""
    rendered = {m["name"]: m["body"] for m in MARKER.finditer(render(text))}
    return [m["name"] for m in MARKER.finditer(text) if rendered[m["name"]] != m["body"]]


#: The files whose marked sections are rendered: the README, every page of the docs, and the
#: side-by-side table at the top of benchmarks/results.md (the rest of that file is the
#: suite's own output).
DOCUMENTS = (ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")),
             ROOT / "benchmarks" / "results.md")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--readme", default=None,
                        help="render this file only (default: README.md, docs/**/*.md and "
                             "benchmarks/results.md)")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if a document differs from the rendered tables")
    args = parser.parse_args(argv)
    paths = [Path(args.readme)] if args.readme else list(DOCUMENTS)
    status = 0
    for path in paths:
        text = path.read_text()
        if args.check:
            stale = differing_sections(text)
            if stale:
                print(f"{path.name}: sections differ from their artifacts: {stale}; run "
                      f"python -m benchmarks.report", file=sys.stderr)
                status = 1
        else:
            write_text_atomic(path, render(text))
    return status


if __name__ == "__main__":
    raise SystemExit(main())
