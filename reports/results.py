"""The shipped settings' results (docs/results.md): the configs' metrics, the split before
and after, the chemostat against its best constant input, the default knots, and the test
suites' durations."""

from __future__ import annotations

from jaxmpc.diagnostics import window_label
from benchmarks.configs import RESULT_CONFIGS
from reports.artifacts import load, measured, note, reproduce
from reports.beyond_steady import MARGIN_STUDY, TIME_BLOCKS_STUDY



def _describe(metrics: dict) -> str:
    settings = metrics["settings"]
    knots = "{" + ",".join(str(k) for k in settings["controller"]["profile"]["knots"]) + "}"
    # The search in words, as the run recorded it: "<solver>, <n> start(s) x <budget>".
    starts_and_budget = metrics["search"].split(", ", 1)[1]
    return f"{settings['surrogate']['kind']}, {knots}, {starts_and_budget}"


def results_table() -> str:
    runs = {name: load(f"docs/results/configs/{name}.json") for name in RESULT_CONFIGS}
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
    # A setting with rounds learns from its check runs too: not the same data as the others.
    lines.append("| plant samples (excitation, then rounds) | " + " | ".join(
        f"{m['data']['plant_samples']:,}" for m in runs.values()) + " |")
    return "\n".join(lines) + note("docs/results/configs/*.json",
                                   command="python -m benchmarks.configs")


def split_before_after() -> str:
    """The shipped setting per data seed, before (the shuffled split, format 1) and after
    (the time-block split with fixed test rows): the seeds both studies ran."""
    before, after = load(MARGIN_STUDY), load(TIME_BLOCKS_STUDY)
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
    return "\n".join(lines) + note(MARGIN_STUDY, TIME_BLOCKS_STUDY,
                                   commands_of=(TIME_BLOCKS_STUDY,))


def split_configs() -> str:
    """The MLP settings before (the shuffled split, as measured up to 2026-12-18:
    ``docs/results/configs_format1/``) and now, as shipped (the time-block split; mlp_wide
    since 2026-12-24 also with its rounds on check runs, hence its plant samples)."""
    lines = ["| setting | before: mean y [6, 10] / worst (of steady) | before: test MAE / R2 | "
             "now, as shipped: mean y [6, 10] / worst | now: test MAE / R2 | now: plant "
             "samples |", "|---|---|---|---|---|---|"]
    for name in ("mlp_dof2", "mlp_wide", "mlp_dof4"):
        cells = []
        for folder in ("configs_format1", "configs"):
            m = load(f"docs/results/{folder}/{name}.json")
            key, ref = list(m["average"])[-1], m["references"]["steady_opt"]
            cells += [f"{m['average'][key]:.4f} ({m['average'][key] / ref:.3f}) / "
                      f"{m['worst'][key]:.4f} ({m['worst'][key] / ref:.3f})",
                      f"{m['surrogate']['test_mae']:.2e} / {m['surrogate']['test_r2']:.3f}"]
        cells.append(f"{m['data']['plant_samples']:,}")  # m: now's (rounds add samples)
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return "\n".join(lines) + note("docs/results/configs_format1/*.json",
                                   "docs/results/configs/*.json",
                                   command="python -m benchmarks.configs")


def split_leak() -> str:
    """The same record and first fit under each split: how much the shuffled split of
    overlapping windows flatters the test scores."""
    bench = load("benchmarks/split.json")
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
            + measured(bench, "benchmarks/split.json"))


def chemostat_table() -> str:
    lines = ["| case | mean value over the window, closed loop (data) | worst state | best "
             "constant input (grid search, true plant) | its value | ratio | ratio under the "
             "shuffled split (config format 1) | mean bound violation (loop / constant) |",
             "|---|---|---|---|---|---|---|---|"]
    for case in ("siso", "mimo"):
        s = load(f"docs/results/chemostat_{case}.json")
        before = load(f"docs/results/configs_format1/chemostat_{case}.json")
        violation = sum(s["closed_loop_violation"]) / len(s["closed_loop_violation"])
        u = ", ".join(f"{c:.3f}" for c in s["best_constant_input"])
        lines.append(
            f"| {s['config']['name']} [{s['window'][0]:g}, {s['window'][1]:g}] | "
            f"{s['closed_loop_mean_value']:.4f} | {s['closed_loop_worst_value']:.4f} | ({u}) | "
            f"{s['best_constant_value']:.4f} | **{s['ratio_to_best_constant']:.4f}** | "
            f"{before['ratio_to_best_constant']:.4f} | "
            f"{violation:.4f} / {s['best_constant_violation']:.4f} |")
    return "\n".join(lines) + note("docs/results/chemostat_siso.json",
                                   "docs/results/chemostat_mimo.json",
                                   "docs/results/configs_format1/chemostat_*.json",
                                   commands_of=("docs/results/chemostat_siso.json",
                                                "docs/results/chemostat_mimo.json"))


def default_knots() -> str:
    """The default knots (the ramp) against the paper's {0, 10} on both example plants,
    each over 3 data seeds (the configs' own [study])."""
    lines = ["| plant (score, window) | knots | mean over seeds | worst seed | best seed | "
             "worst scenario |", "|---|---|---|---|---|---|"]
    for path in ("docs/results/default_knots_cstr.json", "docs/results/default_knots_chemostat.json"):
        study = load(path)
        what = "mean y" if study["study"]["metric"] == "mean_y" else "productivity D X"
        for name, v in study["variants"].items():
            o = v["over_seeds"][study["headline"]]
            lines.append(f"| {study['plant']} ({what}, {window_label(study['headline'])}) | {name} | "
                         f"**{o['mean']:.4f}** | {o['worst']:.4f} | {o['best']:.4f} | "
                         f"{v['worst_scenario']:.4f} |")
    # Measured before config format 2: the chemostat's study under the shuffled split.
    return "\n".join(lines) + ("\n\nBoth studies ran before the time-block split (config "
                              "format 1: the shuffled split for both plants)."
                              + note("docs/results/default_knots_cstr.json",
                                     "docs/results/default_knots_chemostat.json"))


def suite_durations() -> str:
    suites = load("docs/results/test_suites.json")

    def minutes(values):
        low, high = round(min(values) / 60), round(max(values) / 60)
        return f"{low} minutes" if low == high else f"{low}-{high} minutes"

    return (f"The default suite takes about {minutes(suites['default_s'])} on two cores, the "
            f"slow suite (`-m slow`: the headline checks) about {minutes(suites['slow_s'])} "
            f"(`docs/results/test_suites.json`).\n")



SECTIONS = {
    "reproduce-results": lambda: reproduce(extra=(
        "python -m benchmarks.configs", "jaxmpc run paper_dof2 --out runs/paper_dof2",
        "jaxmpc run paper_dof4 --out runs/paper_dof4",
        "python examples/compare_surrogates.py --setting both --out runs/compare")),
    "results": results_table,
    "split-before-after": split_before_after,
    "split-leak": split_leak,
    "split-configs": split_configs,
    "chemostat": chemostat_table,
    "default-knots": default_knots,
    "suite-durations": suite_durations,
}
