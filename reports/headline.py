"""The front page's table (README.md, docs/index.md): one row per headline result, each from
its page's artifacts."""

from __future__ import annotations

from pathlib import Path

from jaxmpc.diagnostics import window_label
from reports import peers, rematch
from reports.artifacts import ROOT, load
from reports.beyond_steady import SHIPPED_5_29, TARGET
from reports.family import FAMILY_STUDIES
from reports.honest_fit import MLP_WIDE_CONFIRM, MLP_WIDE_SHIPPED

def family_headline() -> tuple[str, str, str]:
    """The front page's row of the plant family: the choosing members and both held-out
    draws, as shipped."""
    overs = {which: next(iter(load(FAMILY_STUDIES[which])["family"]["summary"].values()))[
        "over_family"] for which in ("choosing", "held-out", "held-out-20")}
    choosing, held_out = overs["choosing"], [overs["held-out"], overs["held-out-20"]]
    everyone = [choosing, *held_out]
    means = " / ".join(f"{o['mean']:.3f}" for o in everyone)
    return (f"The chemostat's shipped settings on chemostats nobody tuned: "
            f"{choosing['n_members']} choosing + "
            f"{' + '.join(str(o['n_members']) for o in held_out)} held-out members "
            f"x 3 data seeds",
            f"{means} of each member's best constant input (worst member "
            f"{min(o['worst_member_mean'] for o in everyone):.3f}, "
            f"worst run {min(o['worst_run'] for o in everyone):.3f}, "
            f"{sum(o['runs_below_0.95'] for o in everyone)} runs below 0.95)",
            "docs/studies/plant-family.md")


def beyond_steady_headline(steady: float) -> tuple[str, str, str]:
    """The shipped beyond-steady setting over data seeds 5-29 on one version of the code:
    its studies' variants that are the shipped setting, pooled."""
    studies = [(load(path), variant) for path, variant in SHIPPED_5_29]
    headline = studies[0][0]["headline"]
    runs = sorted((run for study, name in studies for run in study["variants"][name]["seeds"]),
                  key=lambda run: run["data_seed"])
    means = [run["mean"][headline] for run in runs]
    scenarios = [x for run in runs for x in run["per_state"]]
    seeds = [run["data_seed"] for run in runs]
    return (f"Beyond the steady optimum (`configs/beyond_steady.toml`), {len(seeds)} data "
            f"seeds ({seeds[0]}-{seeds[-1]}) x {studies[0][0]['n_states']} initial states, "
            f"one version of the code",
            f"long-run mean y {window_label(headline)} {sum(means) / len(means):.4f} over the "
            f"seeds (worst seed {min(means):.4f}, best {max(means):.4f}; "
            f"{sum(m >= TARGET for m in means)} of {len(means)} at or above {TARGET}); worst "
            f"scenario {min(scenarios):.4f} ({min(scenarios) / steady:.2f} x steady), "
            f"{sum(x < steady for x in scenarios)} of {len(scenarios)} below steady; "
            f"{sum(run['n_collapsed'] for run in runs)} collapsed; "
            f"{max(run['plant_samples'] for run in runs):,} plant samples",
            "docs/studies/beyond-steady.md")


def smooth_path_headline(steady: float) -> tuple[str, str, str]:
    """The shipped mlp_wide (the confirmation's variant that it ships) on the data seeds and
    states its confirmation named before the runs."""
    study = load(MLP_WIDE_CONFIRM)
    shipped = study["variants"][MLP_WIDE_SHIPPED]
    over = shipped["over_seeds"][study["headline"]]
    seeds = [s["data_seed"] for s in shipped["seeds"]]
    return (f"The smooth path (`mlp_wide`): an MLP ensemble, many vmapped starts + gradient, "
            f"the paper's two knots, rounds on its own check runs; {len(seeds)} data seeds x "
            f"{study['n_states']} initial states nobody chose on",
            f"mean y {window_label(study['headline'])} at {over['mean'] / steady:.3f} of the "
            f"steady optimum over the seeds (worst seed {over['worst'] / steady:.3f}, worst "
            f"scenario {shipped['worst_scenario'] / steady:.3f}); {shipped['n_collapsed']} "
            f"collapsed; {shipped['max_plant_samples']:,} plant samples",
            "docs/studies/honest-fit.md")


def headline_table(pages: str = "docs/") -> str:
    """The front page's table; ``pages``: the path from the document to the docs' pages."""
    paper = {n: load(f"docs/results/configs/{n}.json") for n in ("paper_dof2", "paper_dof4")}
    late = list(paper["paper_dof2"]["average"])[1]
    steady = paper["paper_dof2"]["references"]["steady_opt"]
    speed = [r["speedup_wall"] for r in load("benchmarks/baseline.json")["rows"]
             if r["surrogate"].startswith("forest")]
    latency = {r["mode"]: r for r in load("benchmarks/latency.json")["rows"]}["isolated"]
    scale_bench = load("benchmarks/scale.json")
    scale = max(scale_bench["rows"], key=lambda r: r["states"])
    fraction = " / ".join(f"{paper[n]['fraction_of']['steady_opt'][late]:.3f}" for n in paper)
    rows = [
        ("Paper parity: the paper's forest + Torczon, its settings A / B",
         f"mean y {window_label(late)} at {fraction} of the steady optimum {steady:.4f}",
         "docs/results.md"),
        smooth_path_headline(steady),
        beyond_steady_headline(steady),
        family_headline(),
        # The rematch's row replaces the earlier side by side on a plant it has judged.
        *(rematch.headline(plant) or peers.headline(plant) for plant in peers.PLANTS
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
    return "\n".join(lines) + "\n\n(From the JSON artifacts each page names; `python -m reports`.)\n"



SECTIONS = {
    "headline": headline_table,
    "headline-docs": lambda: headline_table(pages=""),
}
