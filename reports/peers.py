"""The side by side's tables and front-page rows (docs/studies/peers.md), rendered from its
artifacts: the side by side's (``benchmarks/peers/<plant>.json``: the peers, per budget and
data seed), our study artifacts it names (ours, read on the same seeds) and the alternated
timing run (``benchmarks/peers/timing_<plant>.json``). Its figure: :mod:`reports.peers_figure`.
"""

from __future__ import annotations

import numpy as np

from jaxmpc.diagnostics import window_label
from reports.artifacts import ROOT, command_of, load
from reports.beyond_steady import study_distribution

#: Per plant: the side by side's artifact, its timing run, and our method's label.
PLANTS = {
    "cstr": ("benchmarks/peers/cstr.json", "benchmarks/peers/timing_cstr.json",
             "ours (beyond_steady)"),
    "chemostat": ("benchmarks/peers/chemostat.json", "benchmarks/peers/timing_chemostat.json",
                  "ours (chemostat)"),
}
#: Our other settings, each at its own budget (its study variant's plant samples), judged on
#: the same states and windows: ``(label, study artifact, variant)``.
OUR_OTHER_SETTINGS = {
    "cstr": (("ours, paper path (paper_dof2)", "docs/results/peers_cstr_paper_path_study.json",
              "paper path"),
             ("ours, MLP path (mlp_dof2)", "docs/results/peers_cstr_mlp_path_study.json",
              "mlp path")),
    "chemostat": (("ours, MLP path", "docs/results/peers_chemostat_mlp_path_study.json",
                   "mlp path"),),
}


def plant_runs(plant: str) -> dict:
    """The side by side of ``plant`` as one table of runs: ``runs[budget][method][seed] =
    {"mean", "worst", "collapsed"}`` (ours first, read from its study artifact on the same
    seeds), with the yardstick, the headline window, the states, the timing run and the main
    budget (the largest the peers ran at)."""
    path, timing_path, label = PLANTS[plant]
    bench = load(path)
    runs, study = {}, None
    for budget, entry in sorted(bench["budgets"].items(), key=lambda kv: int(kv[0])):
        study = load(entry["ours"]["artifact"])
        runs[int(budget)] = {label: study_runs(study, entry["ours"]["variant"], entry["seeds"]),
                             **{method: {seed: {k: run[k] for k in ("mean", "worst", "collapsed")}
                                         for seed, run in per_seed.items()
                                         if int(seed) in entry["seeds"]}
                                for method, per_seed in entry["methods"].items()}}
    others = []
    for other, artifact, variant in OUR_OTHER_SETTINGS.get(plant, ()):
        if (ROOT / artifact).exists():
            setting = load(artifact)
            budget = int(setting["variants"][variant]["max_plant_samples"])
            runs.setdefault(budget, {})[other] = study_runs(setting, variant)
            others.append(other)
    runs = dict(sorted(runs.items()))
    timing = load(timing_path) if (ROOT / timing_path).exists() else None
    return {"bench": bench, "path": path, "label": label, "runs": runs, "study": study,
            "ours": {label, *others}, "main_budget": max(map(int, bench["budgets"])),
            "headline": study["headline"], "reference": study["reference"],
            "yardstick": study["references"][study["reference"]], "timing": timing,
            "timing_path": timing_path}


def study_runs(study: dict, variant: str, seeds=None) -> dict:
    """A study artifact's runs of ``variant`` by data seed (``seeds`` only, if given):
    ``{seed: {"mean", "worst", "collapsed"}}`` over its headline window."""
    headline = study["headline"]
    return {str(s["data_seed"]): {"mean": s["mean"][headline], "worst": s["worst"][headline],
                                  "collapsed": s["n_collapsed"]}
            for s in study["variants"][variant]["seeds"]
            if seeds is None or s["data_seed"] in seeds}


def over_seeds(per_seed: dict) -> dict:
    """Mean over the seeds, the worst seed's mean, the worst scenario, collapses, seeds."""
    means = [r["mean"] for r in per_seed.values()]
    return {"mean": float(np.mean(means)), "worst_seed": float(min(means)),
            "best_seed": float(max(means)),
            "worst": float(min(r["worst"] for r in per_seed.values())),
            "collapsed": sum(r["collapsed"] for r in per_seed.values()),
            "n_seeds": len(means)}


#: The side by side re-measured through the study route (every method a variant of one
#: ``jaxmpc study``, :mod:`jaxmpc.methods`): ``(study artifact, the side-by-side artifact's
#: budget, {study variant: the side-by-side method})``.
REMATCH = {
    "chemostat": ("docs/results/peers_chemostat_methods_study.json", 30000,
                  {"cost identification": "ours (chemostat)",
                   "learned dynamics x1": "learned_dynamics x1", "deepc": "deepc"}),
}


def methods_rematch(name: str) -> str:
    """Each method's mean per data seed through the study route, beside the side-by-side
    artifact's figure for the same method, budget and seed (and the change)."""
    path, budget, methods = REMATCH[name]
    study, plant = load(path), plant_runs(name)
    before = plant["runs"][budget]
    headline, yardstick = study["headline"], plant["yardstick"]
    lines = [f"| method | data seed | through the study, {window_label(headline)} (of "
             f"{plant['reference']}) | side-by-side artifact | change |", "|---|---|---|---|---|"]
    for variant, method in methods.items():
        for seed in study["variants"][variant]["seeds"]:
            now = seed["mean"][headline]
            then = before[method][str(seed["data_seed"])]["mean"]
            lines.append(f"| {variant} | {seed['data_seed']} | {now:.4f} ({now / yardstick:.3f}) "
                         f"| {then:.4f} ({then / yardstick:.3f}) | {now - then:+.4f} |")
    return "\n".join(lines) + f"\n\n(From `{path}` (`{command_of(path)}`) and `{plant['path']}`.)"


def _search_budget(method: str, plant: str) -> str:
    """The search of our other setting ``method`` on ``plant``, in words, as its study
    recorded it: ``"torczon+gradient, 1 start(s) x 30 iterations + 30 gradient steps"``."""
    artifact, variant = next((a, v) for label, a, v in OUR_OTHER_SETTINGS[plant]
                             if label == method)
    return load(artifact)["variants"][variant]["search"]


def metric_label(plant: dict) -> str:
    metric = "long-run mean y" if plant["bench"]["metric"] == "mean_y" else "productivity"
    return f"{metric} {window_label(plant['headline'])}"


def _ms(timing: dict | None, method: str | None) -> str:
    if timing is None or method not in timing["methods"]:
        return "-"
    row = timing["methods"][method]
    return f"{row['median_ms']:.2f} ({row['min_ms']:.2f}–{row['max_ms']:.2f})"


def _timing_text(plant: dict) -> str:
    timing = plant["timing"]
    if timing is None:
        return ""
    qp = timing["methods"]["deepc"]["qp_solve_median_ms"]
    return (f" ms per decision: one alternated run ({timing['rounds']} rounds, "
            f"{timing['states']} states x {timing['decisions_per_round'] // timing['states']} "
            f"decisions, data seed {timing['data_seed']}), the closed loop's wall time over "
            f"its decisions, plant steps included and compilation not, median (range); "
            f"DeePC's QP alone {qp:.2f} ms ({timing['machine']}; "
            f"`{plant['timing_path']}`, `{timing['command']}`).")


def main_budget_table(name: str) -> str:
    """Every method at the largest budget: the mean over the seeds and its worst cases."""
    plant = plant_runs(name)
    budget = plant["main_budget"]
    entry = plant["bench"]["budgets"][str(budget)]
    label, yard = plant["label"], plant["yardstick"]
    lines = [f"| method | mean over seeds (of {plant['reference']}) | worst seed | "
             "worst scenario | collapsed | evaluations / decision | ms / decision |",
             "|---|---|---|---|---|---|---|"]
    for method, per_seed in plant["runs"][budget].items():
        o = over_seeds(per_seed)
        if method == label:
            evals = f"{entry['our_evaluations_per_decision']}"
            timed = "ours"
        elif method == "deepc":
            evals, timed = "one QP", "deepc"
        elif method in plant["ours"]:  # another of our settings: its search's budget
            evals, timed = _search_budget(method, name), None
        else:
            run = next(iter(entry["methods"][method].values()))
            evals, timed = f"{run['evaluations_per_decision']:.0f}", method
        lines.append(f"| {method} | {o['mean']:.4g} ({o['mean'] / yard:.3f}) | "
                     f"{o['worst_seed']:.4g} | {o['worst']:.4g} | {o['collapsed']} | {evals} | "
                     f"{_ms(plant['timing'], timed)} |")
    perfect = plant["study"].get("perfect_model")
    if perfect:
        ceiling = [s[plant["headline"]] for s in perfect["per_state"]]
        lines.append(f"| perfect model | {np.mean(ceiling):.4g} ({np.mean(ceiling) / yard:.3f})"
                     f" | - | {min(ceiling):.4g} | 0 | gradient through the plant | - |")
    grid = entry["validation"].get("deepc")
    text = (f"\n\n{budget:,} plant samples per data seed for every method; data seeds "
            f"{entry['seeds']}, {plant['study']['n_states']} initial states each, "
            f"{metric_label(plant)}; in brackets the fraction of {plant['reference']} "
            f"({yard:.4g}). Ours from `{entry['ours']['artifact']}` (variant "
            f"\"{entry['ours']['variant']}\"); a collapse is a scenario below "
            f"{plant['study']['collapse_threshold']:.4g}; evaluations per decision as each "
            f"search counts them (value and gradient as one).")
    if grid:
        text += _grid_text(plant, grid)
    return "\n".join(lines) + text + _timing_text(plant) + _commands(plant)


def _grid_text(plant: dict, grid: dict) -> str:
    """DeePC's validation ``grid`` (``{"grid": {key: value}, "chosen": key}``) in words."""
    return (f" DeePC's `lambda_g, lambda_y` were chosen on a validation run (data seed "
            f"{plant['bench']['validation_seed']}, "
            f"{plant['bench']['validation_states']['n']} other states) from the grid "
            + ", ".join(f"({k.replace(',', ', ')}): {v:.4g}"
                        for k, v in sorted(grid["grid"].items(),
                                           key=lambda kv: tuple(map(float, kv[0].split(",")))))
            + f"; chosen ({grid['chosen'].replace(',', ', ')}).")


def _commands(plant: dict) -> str:
    bench = plant["bench"]
    return (f"\n\n(From `{plant['path']}`, {bench['machine']}; the commands "
            f"that made it: the Reproduce section.)\n")


def reproduce(name: str) -> str:
    """The commands that made the side by side's artifact on ``name``, one per line, in the
    order they ran (each a run of ``benchmarks/peers/side_by_side.py``, which the study route
    replaced: ``git show ecd2c1c^:benchmarks/peers/side_by_side.py``)."""
    path = PLANTS[name][0]
    bench = load(path)
    return (f"`{path}`:\n\n```bash\n" + "\n".join(bench["commands"])
            + "\n```\n")


def budgets_table(name: str) -> str:
    """Every method at every budget: the mean over the seeds (the worst seed, the worst
    scenario, the seeds and the collapsed scenarios). A decision's time does not depend on the
    budget (the models' sizes and DeePC's columns are fixed): it is the main table's."""
    plant = plant_runs(name)
    budgets = sorted(plant["runs"])
    methods = list(dict.fromkeys(m for b in budgets for m in plant["runs"][b]))
    lines = ["| method | " + " | ".join(f"{b:,} samples" for b in budgets) + " |",
             "|---|" + "---|" * len(budgets)]
    for method in methods:
        cells = []
        for budget in budgets:
            per_seed = plant["runs"][budget].get(method)
            if not per_seed:
                cells.append("-")
                continue
            o = over_seeds(per_seed)
            cells.append(f"{o['mean']:.4g} (worst seed {o['worst_seed']:.4g}, worst scenario "
                         f"{o['worst']:.4g}; {o['n_seeds']} seeds, {o['collapsed']} collapsed)")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    lead = leads(plant)
    text = (f"\n\n{metric_label(plant)}, mean over the data seeds; {plant['reference']} is "
            f"{plant['yardstick']:.4g}; the plant samples are per data seed, the same for every "
            f"method at a budget (ours: excitation and rounds together). Ours leads every peer "
            f"on the mean and on the worst seed at {sum(lead.values())} of {len(lead)} budgets"
            + (f" (not at {', '.join(f'{b:,}' for b, ok in lead.items() if not ok)})"
               if not all(lead.values()) else "") + ".")
    for budget, entry in sorted(plant["bench"]["budgets"].items(), key=lambda kv: int(kv[0])):
        if int(budget) != plant["main_budget"] and "deepc" in entry["validation"]:
            chosen = entry["validation"]["deepc"]["chosen"]  # the main table lists its grid
            text += (f" At {int(budget):,} samples DeePC's chosen `lambda_g, lambda_y` is "
                     f"({chosen.replace(',', ', ')}).")
    return "\n".join(lines) + text + _commands(plant)


def leads(plant: dict) -> dict[int, bool]:
    """Per budget the peers ran at: whether our setting (``label``) is ahead of every peer
    (a method not in ``ours``) on the mean and on the worst seed."""
    out = {}
    for budget, methods in plant["runs"].items():
        if plant["label"] not in methods:
            continue  # only another of our settings at this budget
        ours = over_seeds(methods[plant["label"]])
        peers = [over_seeds(r) for m, r in methods.items() if m not in plant["ours"] and r]
        out[budget] = all(ours["mean"] > p["mean"] and ours["worst_seed"] > p["worst_seed"]
                          for p in peers)
    return out


def headline(name: str) -> tuple[str, str, str]:
    """The front page's row of the side by side on ``name``."""
    plant = plant_runs(name)
    budget = plant["main_budget"]
    means = {m.split(" (")[0]: over_seeds(r)["mean"] / plant["yardstick"]
             for m, r in plant["runs"][budget].items()}
    lead = leads(plant)
    n_seeds = over_seeds(plant["runs"][budget][plant["label"]])["n_seeds"]
    return (f"The earlier side by side, on the same plant samples but not the same protocol "
            f"(ours tuned on its evaluation seeds, the peers weak; {name}, {n_seeds} data seeds x "
            f"{plant['study']['n_states']} states at {budget:,} samples; "
            f"{len(lead)} budgets)",
            "; ".join(f"{m.replace('_', '-')} {v:.3f}" for m, v in means.items())
            + f" of {plant['reference']} ({metric_label(plant)}); ours ahead on the mean and "
            f"the worst seed at {sum(lead.values())} of {len(lead)} budgets",
            "docs/studies/peers.md")


PREDICTION = {"cstr": "benchmarks/peers/prediction_cstr.json"}


def prediction_table(name: str) -> str:
    """Per data seed, how well each learned model predicts the horizon cost on a record
    neither saw (``benchmarks/peers/prediction.py``)."""
    bench = load(PREDICTION[name])
    lines = ["| data seed | model | median absolute error | windows off by more than the "
             "true cost's std | MAE | R² |", "|---|---|---|---|---|---|"]
    for seed, row in bench["seeds"].items():
        for label, key in (("ours", "ours"), ("learned dynamics", "learned_dynamics")):
            e = row[key]
            lines.append(f"| {seed} | {label} | {e['median_abs_error']:.2e} | "
                         f"{e['share_beyond_std']:.1%} | {e['mae']:.3g} | {e['r2']:.3g} |")
    return "\n".join(lines) + (
        f"\n\nThe horizon cost of {bench['windows']:,} windows, evenly spaced, of the validation "
        f"record (data seed {bench['validation_seed']}, {bench['plant_samples']:,} samples; its "
        f"true cost has mean {bench['true_cost']['mean']:.4f} and standard deviation "
        f"{bench['true_cost']['std']:.4f}), predicted by each model after learning from the "
        f"same {bench['plant_samples']:,} excitation samples of the data seed (no rounds): "
        f"ours from the window's features, the learned-dynamics model by a rollout of the "
        f"horizon under the window's recorded input, scored with the same cost. The MAE and "
        f"R² count every window, so a few rollouts that run away dominate them; the median "
        f"and the share of windows off by more than the true cost's spread do not. "
        f"{bench['machine']}."
        f"\n\n(From `{PREDICTION[name]}`; `{bench['command']}`.)\n")


SECTIONS = {
    "peers-cstr": lambda: main_budget_table("cstr"),
    "peers-budgets-cstr": lambda: budgets_table("cstr"),
    "peers-chemostat": lambda: main_budget_table("chemostat"),
    "peers-budgets-chemostat": lambda: budgets_table("chemostat"),
    "peers-methods-chemostat": lambda: methods_rematch("chemostat"),
    "peers-prediction-cstr": lambda: prediction_table("cstr"),
    "peers-reproduce-cstr": lambda: reproduce("cstr"),
    "peers-reproduce-chemostat": lambda: reproduce("chemostat"),
    "peers-methods-chemostat-distribution": lambda: study_distribution(REMATCH["chemostat"][0]),
}
