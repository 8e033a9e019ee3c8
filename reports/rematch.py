"""The fair rematch (docs/studies/rematch.md): its protocol (studies/rematch_protocol.toml),
each method's validation grid and the setting the protocol's rule chooses from it, rendered
from the validation studies' artifacts."""

from __future__ import annotations

import tomllib
from pathlib import Path

from reports.artifacts import ROOT, command_of, load, note

REMATCH = ROOT / "studies" / "rematch"
PROTOCOL = tomllib.loads((ROOT / "studies" / "rematch_protocol.toml").read_text())
#: A tie on the validation mean within this fraction goes to the better worst seed.
TIE = 1e-3


def artifact_of(study_file: Path) -> str:
    """The artifact of a study file (``docs/results/<stem>_study.json``, as every study's)."""
    return f"docs/results/{study_file.stem}_study.json"


def reference_of(study: dict) -> tuple[str, float]:
    """A study artifact's reference: its name and its value."""
    return study["reference"], study["references"][study["reference"]]


def of_reference(value: float, of: float) -> str:
    """A table cell: ``value`` and, in brackets, its fraction of the reference ``of``."""
    return f"{value:.4f} ({value / of:.3f})"


def validation_files(plant: str, method: str) -> list[Path]:
    """The validation study files of ``method`` on ``plant`` (one grid, one or more files)."""
    return sorted(REMATCH.glob(f"rematch_{plant}_validation_{method}*.toml"))


def grid_runs(plant: str, method: str) -> dict[str, dict]:
    """``{variant: its over-seeds summary of the headline}`` over the method's validation
    artifacts (``{}`` while one is missing)."""
    runs = {}
    for path in validation_files(plant, method):
        artifact = ROOT / artifact_of(path)
        if not artifact.exists():
            return {}
        study = load(artifact_of(path))
        headline = study["headline"]
        _, reference = reference_of(study)
        for name, variant in study["variants"].items():
            runs[name] = variant["over_seeds"][headline] | {
                "headline": headline, "reference": reference, "reference_name": study["reference"],
                "worst_scenario": variant["worst_scenario"],
                "over_budget": variant["max_plant_samples"] > PROTOCOL["plants"][plant][
                    "main_budget"]}
    return runs


def validation_winner(runs: dict[str, dict]) -> str:
    """The protocol's rule: among the variants within the budget (item 6), the best mean over
    the validation runs; a mean within :data:`TIE` of the best goes to the better worst
    seed."""
    runs = {name: r for name, r in runs.items() if not r.get("over_budget")}
    best = max(r["mean"] for r in runs.values())
    close = [name for name, r in runs.items() if r["mean"] >= best - TIE * abs(best)]
    return max(close, key=lambda name: runs[name]["worst"])


def validation_table(plant: str) -> str:
    """Every method's grid on ``plant``'s validation cases: mean, worst and best seed, and
    the variant the rule chooses."""
    spec, cases = PROTOCOL["plants"][plant], PROTOCOL["validation"]
    lines, sources = [], []
    for method in PROTOCOL["methods"]["names"]:
        runs = grid_runs(plant, method)
        if not runs:
            lines.append(f"| {method} | (not run yet) | | | | | |")
            continue
        sources += [artifact_of(p) for p in validation_files(plant, method)]
        winner = validation_winner(runs)
        for name, r in runs.items():
            mark = ("**chosen**" if name == winner else
                    "over the budget: out of the grid" if r["over_budget"] else "")
            of = r["reference"]
            lines.append(f"| {method} | {name} | {of_reference(r['mean'], of)} | "
                         f"{of_reference(r['worst'], of)} | {r['best']:.4f} | "
                         f"{r['worst_scenario']:.4f} | {mark} |")
    header = [f"| method | variant | {spec['headline']} over the validation seeds (of the "
              f"reference) | worst seed | best seed | worst scenario | |",
              "|---|---|---|---|---|---|---|"]
    reference = next((r for m in PROTOCOL["methods"]["names"]
                      for r in grid_runs(plant, m).values()), None)
    brackets = ("" if reference is None else
                f" In brackets: the fraction of the reference ({reference['reference_name']}, "
                f"{reference['reference']:.4f}).")
    text = "\n".join(header + lines) + (
        f"\n\nValidation cases: data seeds {', '.join(map(str, cases['data_seeds']))} x "
        f"{spec['n_states']} states drawn with state seed {cases['state_seed']}, at "
        f"{spec['main_budget']:,} plant samples with the same rounds for every method."
        + brackets)
    return text + (note(*sources) if sources else "")


def evaluation_table(plant: str) -> str:
    """Every method's chosen setting on ``plant``'s evaluation cases, with and without the
    rounds: mean over the seeds, worst and best seed, worst scenario, collapsed scenarios and
    plant samples (methods whose evaluation has not run are named)."""
    spec, cases = PROTOCOL["plants"][plant], PROTOCOL["evaluation"]
    timing_path = f"benchmarks/rematch_timing_{plant}.json"
    timing = load(timing_path)["methods"] if (ROOT / timing_path).exists() else {}
    lines = [f"| method | setting | {spec['headline']} over the evaluation seeds (of the "
             f"reference) | worst seed | best seed | worst scenario | collapsed | plant "
             f"samples / seed | evaluations / decision | ms / decision |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    sources, waiting, reference = [], [], None
    for method in PROTOCOL["methods"]["names"]:
        path = REMATCH / f"rematch_{plant}_evaluation_{method}.toml"
        artifact = artifact_of(path)
        if not (ROOT / artifact).exists():
            waiting.append(method)
            continue
        sources.append(artifact)
        study = load(artifact)
        headline = study["headline"]
        reference = reference_of(study)
        of = reference[1]
        for name, variant in study["variants"].items():
            over = variant["over_seeds"][headline]
            lines.append(f"| {method} | {name} | {of_reference(over['mean'], of)} | "
                         f"{of_reference(over['worst'], of)} | {over['best']:.4f} | "
                         f"{of_reference(variant['worst_scenario'], of)} | "
                         f"{variant['n_collapsed']} | "
                         f"{variant['max_plant_samples']:,} | {per_decision(timing, method)} |")
    text = "\n".join(lines) + (
        f"\n\nEvaluation cases: data seeds {', '.join(map(str, cases['data_seeds']))} x "
        f"{spec['n_states']} states drawn with state seed {cases['state_seed']}, named before "
        f"the runs.")
    if reference:
        text += f" In brackets: the fraction of the reference ({reference[0]}, {reference[1]:.4f})."
    if timing:
        text += (" Per decision: the chosen setting's mean evaluations of its learned model "
                 "(DeePC: its QPs, one a cost linearisation) and its ms, as batched throughput "
                 "(the closed loop's wall "
                 "time over its decisions, all scenarios in one batch), the median of one "
                 "alternated run with its range.")
        sources.append(timing_path)
    if waiting:
        text += f" Not run yet: {', '.join(waiting)}."
    if not sources:
        return text.split("\n\n", 1)[1]  # no table before any run
    return text + note(*sources)


def per_decision(timing: dict, method: str) -> str:
    """``evaluations | ms (range)`` of ``method``'s row in a timing artifact (blank cells
    while it has none)."""
    row = timing.get(method)
    if row is None:
        return " |"
    n = row["evaluations_per_decision"]
    evaluations = (f"{n:.0f} QP{'s' if n != 1 else ''}" if method == "deepc" else f"{n:.0f}")
    return (f"{evaluations} | {row['median_ms']:.2f} ({row['min_ms']:.2f}-"
            f"{row['max_ms']:.2f})")


def ceilings_table(plant: str) -> str:
    """The controls on ``plant``'s evaluation states (``rematch_<plant>_ceilings.toml``):
    every planner on the true plant, the perfect-model ceiling first, as the mean and worst
    scenario of the headline and the fraction of the reference."""
    path = REMATCH / f"rematch_{plant}_ceilings.toml"
    artifact = artifact_of(path)
    if not (ROOT / artifact).exists():
        return f"Not run yet: `{path.relative_to(ROOT).as_posix()}`."
    study = load(artifact)
    headline, (name, of) = study["headline"], reference_of(study)
    lines = [f"| planned on the true plant | {PROTOCOL['plants'][plant]['headline']} (of the "
             f"reference) | worst scenario | collapsed | search |", "|---|---|---|---|---|"]
    for variant_name, variant in study["variants"].items():
        over = variant["over_seeds"][headline]
        lines.append(f"| {variant_name} | {of_reference(over['mean'], of)} | "
                     f"{of_reference(variant['worst_scenario'], of)} | "
                     f"{variant['n_collapsed']} | {variant['search']} |")
    seeds = sorted({s["data_seed"] for v in study["variants"].values() for s in v["seeds"]})
    text = "\n".join(lines) + (
        f"\n\nOn the evaluation states ({study['n_states']} drawn with state seed "
        f"{PROTOCOL['evaluation']['state_seed']}); nothing is learned, so data seed "
        f"{', '.join(map(str, seeds))} stands for all. In brackets: the fraction of the "
        f"reference ({name}, {of:.4f}).")
    return text + note(artifact)


def budget_runs(plant: str):
    """Every method's chosen setting at each budget of ``plant``, with rounds: the lower
    budgets' runs (``rematch_<plant>_budgets_<method>.toml``, the first evaluation seeds) and
    the main budget's (its evaluation file, every evaluation seed). Returns
    ``({method: [(plant samples, setting, variant, (reference name, value))]}, sources,
    waiting)``, each method's runs by budget."""
    runs, sources, waiting = {}, [], []
    for method in PROTOCOL["methods"]["names"]:
        rows = []
        for kind in ("budgets", "evaluation"):
            path = REMATCH / f"rematch_{plant}_{kind}_{method}.toml"
            if not (ROOT / artifact_of(path)).exists():
                waiting.append(path.stem)
                continue
            sources.append(artifact_of(path))
            study = load(artifact_of(path))
            rows += [(variant["max_plant_samples"], name,
                      variant | {"over": variant["over_seeds"][study["headline"]]},
                      reference_of(study))
                     for name, variant in study["variants"].items()
                     if "without rounds" not in name]  # the evaluation table shows it
        runs[method] = sorted(rows, key=lambda row: row[0])
    return runs, sources, waiting


def budgets_table(plant: str) -> str:
    """Every method's chosen setting at each budget of ``plant`` (:func:`budget_runs`)."""
    spec = PROTOCOL["plants"][plant]
    lines = [f"| method | setting | plant samples | data seeds | {spec['headline']} (of the "
             f"reference) | worst seed | worst scenario | collapsed |",
             "|---|---|---|---|---|---|---|---|"]
    runs, sources, waiting = budget_runs(plant)
    lines += [f"| {method} | {name} | {samples:,} | {len(variant['seeds'])} | "
              f"{of_reference(variant['over']['mean'], of)} | "
              f"{of_reference(variant['over']['worst'], of)} | "
              f"{variant['worst_scenario']:.4f} | {variant['n_collapsed']} |"
              for method, rows in runs.items() for samples, name, variant, (_, of) in rows]
    text = "\n".join(lines) + (
        f"\n\nBelow the main budget ({spec['main_budget']:,}) each method runs the setting "
        f"validation chose, with the rounds the protocol's rule leaves it, on data seeds "
        f"{', '.join(map(str, PROTOCOL['lower_budgets']['data_seeds']))}.")
    if waiting:
        text += f" Not run yet: {', '.join(waiting)}."
    if not sources:
        return text.split("\n\n", 1)[1]  # no table before any run
    return text + note(*sources)


OURS = "cost_identification"


def leads(plant: str, budgets_run=None) -> dict[int, bool] | None:
    """Per budget of ``plant``: whether ours is ahead of the strongest peer on the mean and
    on the worst seed (the issue's goal), or ``None`` while a method's budgets have not all
    run. ``budgets_run``: :func:`budget_runs` of ``plant``, when the caller has read it."""
    runs, _, waiting = budgets_run or budget_runs(plant)
    if waiting:
        return None
    by_budget = {method: {samples: variant["over"] for samples, _, variant, _ in rows}
                 for method, rows in runs.items()}
    budgets = PROTOCOL["plants"][plant]["budgets"]
    if any(sorted(b) != budgets for b in by_budget.values()):
        return None
    peers = [m for m in by_budget if m != OURS]
    return {b: all(by_budget[OURS][b][k] > by_budget[m][b][k] for m in peers
                   for k in ("mean", "worst")) for b in budgets}


def headline(plant: str) -> tuple[str, str, str] | None:
    """The front page's row of the rematch on ``plant``, once every method has run every
    budget (``None`` before)."""
    budgets_run = budget_runs(plant)
    lead = leads(plant, budgets_run)
    if lead is None:
        return None
    spec, cases = PROTOCOL["plants"][plant], PROTOCOL["evaluation"]
    runs, _, _ = budgets_run
    main = {method: next(v for s, _, v, _ in rows if s == spec["main_budget"])
            for method, rows in runs.items()}
    reference, of = next(ref for rows in runs.values() for _, _, _, ref in rows)
    order = sorted(main, key=lambda m: -main[m]["over"]["mean"])
    name = {OURS: "ours"}
    cells = "; ".join(f"{name.get(m, m).replace('_', '-')} {main[m]['over']['mean'] / of:.3f} "
                      f"(worst seed {main[m]['over']['worst'] / of:.3f})" for m in order)
    return (f"The fair rematch ({plant}): every method tuned on validation cases only, judged "
            f"on {len(cases['data_seeds'])} data seeds x {spec['n_states']} states no choice "
            f"had seen, the same rounds for all; {len(lead)} budgets",
            f"at {spec['main_budget']:,} samples {cells} of {reference} "
            f"({spec['headline']}); ours ahead of the strongest peer on the mean and the "
            f"worst seed at {sum(lead.values())} of {len(lead)} budgets",
            "docs/studies/rematch.md")


def cost_table() -> str:
    """What each grid of the rematch costs in closed-loop time, as
    ``benchmarks/rematch_sizing_<plant>.json`` measures and projects it, beside the closed
    loop on the validation states that the grid's artifact records where it has run (its
    first variant, the median over the seeds): the check of the projection."""
    lines = ["| plant | method (first variant of its grid) | ms / decision | decisions of a run "
             "(states + check runs) | closed loop on the states, projected (s) | the same, "
             "measured in the grid (s) | closed loop / run (h) | first fit (s) | fits / run (h) | "
             "grid, closed loop + fits (h) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    sources = []
    for plant in PROTOCOL["plants"]:
        sizing_path = f"benchmarks/rematch_sizing_{plant}.json"
        if not (ROOT / sizing_path).exists():
            continue
        sources.append(sizing_path)
        for method, row in load(sizing_path)["methods"].items():
            decisions = row["decisions_per_run"]
            measured = ""
            files = validation_files(plant, method)
            if files and (ROOT / artifact_of(files[0])).exists():
                study = load(artifact_of(files[0]))
                seconds = sorted(s["closed_loop_s"] for s in study["variants"][row["variant"]][
                    "seeds"])
                measured = f"{seconds[len(seconds) // 2]:,.0f}"
                sources.append(artifact_of(files[0]))
            fits = row["fit_hours_per_run"]
            grid = row["closed_loop_hours_per_grid"] + fits * row["grid_runs"]
            lines.append(
                f"| {plant} | {method} ({row['variant']}) | {row['ms_per_decision']:.2f} | "
                f"{decisions['states']:,} + {decisions['checks']:,} | "
                f"{decisions['states'] * row['ms_per_decision'] / 1e3:,.0f} | {measured} | "
                f"{row['closed_loop_hours_per_run']:.2f} | {row['first_fit_s']:,.0f} | "
                f"{fits:.2f} | {grid:.1f} |")
    if not sources:
        return "Not measured yet: `python -m benchmarks.rematch_sizing --plant <plant>`."
    text = "\n".join(lines) + (
        "\n\nOne closed loop a method, timed after it compiles on the validation states "
        "(all in one batch), times the decisions of a validation run; the grid runs every "
        "variant on every validation seed. The check runs are smaller batches, so the closed "
        "loop's figures are lower bounds. A run's fits (the first and one a round) are "
        "counted at its first fit's time each, a lower bound too: a round refits on more "
        "rows. All on this machine's two cores.")
    return text + note(*sources)


def reproduce_rematch() -> str:
    """The commands of every rematch study that has run (each artifact's own), and the study
    files still to run."""
    done, waiting = [], []
    for path in sorted(REMATCH.glob("rematch_*.toml")):
        artifact = artifact_of(path)
        if (ROOT / artifact).exists():
            done.append(command_of(artifact))
        else:
            waiting.append(path.relative_to(ROOT).as_posix())
    text = "```bash\n" + "\n".join(done) + "\n```\n"
    if waiting:
        text += ("\nNot run yet (each file's header names its command): "
                 + ", ".join(f"`{w}`" for w in waiting) + ".\n")
    return text


SECTIONS = {
    "rematch-reproduce": reproduce_rematch,
    "rematch-cost": cost_table,
    "rematch-chemostat-validation": lambda: validation_table("chemostat"),
    "rematch-cstr-validation": lambda: validation_table("cstr"),
    "rematch-chemostat-evaluation": lambda: evaluation_table("chemostat"),
    "rematch-chemostat-ceilings": lambda: ceilings_table("chemostat"),
    "rematch-chemostat-budgets": lambda: budgets_table("chemostat"),
    "rematch-cstr-evaluation": lambda: evaluation_table("cstr"),
    "rematch-cstr-ceilings": lambda: ceilings_table("cstr"),
    "rematch-cstr-budgets": lambda: budgets_table("cstr"),
}


def budget_overrides(plant: str, budget: int, rounds: int, batch: int) -> dict:
    """The rounds and excitation of ``plant`` at ``budget`` plant samples by the protocol's
    rule for lower budgets (``[lower_budgets]``), from the main budget's ``rounds`` and its
    check runs' ``batch`` of samples: ``{"iterate.rounds": ..., "excitation.n_samples": ...}``."""
    main = PROTOCOL["plants"][plant]["main_budget"]
    if budget not in PROTOCOL["plants"][plant]["budgets"]:
        raise ValueError(f"budget = {budget} is not a budget of {plant} "
                         f"({PROTOCOL['plants'][plant]['budgets']})")
    # floor(share x budget / batch), share = (1 + rounds) batch / main, in integers.
    batches = (1 + rounds) * budget // main
    kept = 0 if batches <= 1 else batches - 1
    used = 0 if kept == 0 else (1 + kept) * batch
    return {"iterate.rounds": kept, "excitation.n_samples": budget - used}
