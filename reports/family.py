"""The plant family (docs/studies/plant-family.md): the chemostat's settings judged on members
nobody tuned them for."""

from __future__ import annotations

from jaxmpc.report import family_table, markdown_table
from reports.artifacts import load, note, reproduce

#: The family's study artifacts: the members that informed the settings, and those held out.
FAMILY_STUDIES = {
    "choosing": "docs/results/chemostat_family_choosing.json",
    "held-out": "docs/results/chemostat_family_held_out.json",
    "held-out-20": "docs/results/chemostat_family_held_out_20.json",
    "choosing-levers": "docs/results/chemostat_family_choosing_levers.json",
    "held-out-20-rounds": "docs/results/chemostat_family_held_out_20_rounds.json",
    "held-out-20-perfect-model": "docs/results/chemostat_family_held_out_20_perfect_model.json",
}

#: Side by side on one family: (artifact, variant) columns, the shipped setting first.
COMPARISONS = {
    "choosing-levers": [("choosing", "chemostat defaults"),
                        ("choosing-levers", "deploy all rows"),
                        ("choosing-levers", "deploy all rows, 3 rounds on check runs")],
}


def family_study(which: str) -> str:
    """The per-member and over-the-family table of one plant-family study artifact."""
    artifact = FAMILY_STUDIES[which]
    return family_table(load(artifact)) + note(artifact)


#: One data seed side by side: (artifact, variant) columns, the shipped setting first.
SEED_COMPARISONS = {
    "held-out-20-rounds": (0, [("held-out-20", "chemostat defaults"),
                               ("held-out-20-rounds", "deploy all rows, 3 rounds on check runs"),
                               ("held-out-20-perfect-model",
                                "perfect model, same horizon, ramp and search")]),
}


def member_runs(study: dict) -> dict:
    """Every run of a family study artifact as ``{(variant, member, data_seed): run}``, each
    run its seed record with ``"fraction"`` (its headline mean over the member's reference)
    and ``"worst_fraction"`` (its worst state's) added."""
    runs = {}
    for name, result in study["variants"].items():
        variant, member = study["family"]["runs"][name]
        reference = result["references"][study["reference"]]
        for run in result["seeds"]:
            runs[variant, member, run["data_seed"]] = {
                **run, "fraction": run["mean"][study["headline"]] / reference,
                "worst_fraction": min(run["per_state"]) / reference}
    return runs


def family_seed_comparison(which: str) -> str:
    """Variants of one family on one data seed: a row per member (the run's mean over its
    states / its worst state, as fractions of the member's reference), then the mean over
    the members, the worst run and scenario, and the runs short of 0.98 and 0.95."""
    seed, columns = SEED_COMPARISONS[which]
    per_column = []
    for artifact, variant in columns:
        runs = member_runs(load(FAMILY_STUDIES[artifact]))
        per_column.append({member: (run["fraction"], run["worst_fraction"])
                           for (own, member, data_seed), run in runs.items()
                           if own == variant and data_seed == seed})
    members = list(per_column[0])
    rows = [[member, *(f"{c[member][0]:.3f} / {c[member][1]:.3f}" for c in per_column)]
            for member in members]
    means = [[c[m][0] for m in members] for c in per_column]
    rows += [["**mean over the members**", *(f"**{sum(v) / len(v):.3f}**" for v in means)],
             ["worst run / worst scenario", *(f"{min(v):.3f} / "
                                              f"{min(c[m][1] for m in members):.3f}"
                                              for v, c in zip(means, per_column))],
             ["runs short of 0.98; of 0.95", *(f"{sum(x < 0.98 for x in v)}; "
                                               f"{sum(x < 0.95 for x in v)}" for v in means)]]
    header = [f"member, data seed {seed}: run mean / worst state",
              *(variant for _, variant in columns)]
    paths = list(dict.fromkeys(FAMILY_STUDIES[artifact] for artifact, _ in columns))
    return "\n".join(markdown_table(header, rows)) + "\n" + note(*paths)


def rounds_effect(which: str, without: str, with_rounds: str) -> str:
    """What the rounds did, run by run, in a study with a variant ``without`` rounds and the
    same ``with_rounds``: the runs where no round was kept (their largest difference from the
    variant without: the same first fit), and where one was, both variants' mean and worst
    run."""
    runs = {}
    for (variant, member, data_seed), run in member_runs(load(FAMILY_STUDIES[which])).items():
        kept = any(r["kept"] for r in run["rounds"] if r["round"] > 0)
        runs.setdefault((member, data_seed), {})[variant] = (run["fraction"], kept)
    none = [r for r in runs.values() if not r[with_rounds][1]]
    some = [r for r in runs.values() if r[with_rounds][1]]
    before = [r[without][0] for r in some]
    after = [r[with_rounds][0] for r in some]
    gap = max((abs(r[without][0] - r[with_rounds][0]) for r in none), default=0.0)
    return (f"Of the {len(runs)} runs with rounds, {len(none)} kept no round: they end where "
            f"the run without rounds ends (largest difference {gap:.4f}). The {len(some)} "
            f"that kept one went from {sum(before) / len(before):.4f} (worst run "
            f"{min(before):.3f}) without rounds to {sum(after) / len(after):.4f} (worst run "
            f"{min(after):.3f}) with them." + note(FAMILY_STUDIES[which]))


def family_comparison(which: str) -> str:
    """Variants of one family side by side: a row per member (its mean over the seeds / its
    worst seed, as fractions of its reference), then the family's mean, worst member, worst
    run and worst scenario, and the targets' counts."""
    columns = COMPARISONS[which]
    summaries = [load(FAMILY_STUDIES[artifact])["family"]["summary"][variant]
                 for artifact, variant in columns]
    members = list(summaries[0]["members"])
    rows = [[member, *(f"{s['members'][member]['mean']:.3f} / "
                       f"{s['members'][member]['worst_seed']:.3f}" for s in summaries)]
            for member in members]
    over = [s["over_family"] for s in summaries]
    rows += [["**mean over the family**", *(f"**{o['mean']:.3f}**" for o in over)],
             ["worst member (its mean)", *(f"{o['worst_member_mean']:.3f} ({o['worst_member']})"
                                           for o in over)],
             ["worst run / worst scenario", *(f"{o['worst_run']:.3f} / {o['worst_scenario']:.3f}"
                                              for o in over)],
             ["members at >= 0.98; runs below 0.95",
              *(f"{o['members_at_least_0.98']} of {o['n_members']}; {o['runs_below_0.95']}"
                for o in over)]]
    header = ["member: mean over seeds / worst seed", *(variant for _, variant in columns)]
    paths = list(dict.fromkeys(FAMILY_STUDIES[artifact] for artifact, _ in columns))
    return "\n".join(markdown_table(header, rows)) + "\n" + note(*paths)


#: Operating-point read-backs (examples/chemostat_operating_points.py) of family studies.
OPERATING_POINTS = ("docs/results/chemostat_family_held_out_20_operating_points.json",
                    "docs/results/chemostat_family_choosing_levers_operating_points.json",
                    "docs/results/chemostat_family_held_out_20_rounds_operating_points.json")


def operating_points_table() -> str:
    """Per study and variant: how many scenarios fall short of 0.98 of the best constant
    input, by their long-run dilution rate against D*, and the five worst."""
    rows, worst = [], []
    for path in OPERATING_POINTS:
        points = load(path)
        for variant, tally in points["counts"].items():
            total = sum(tally.values())
            rows.append([points["artifact"], variant, str(total),
                         *(str(tally.get(k, 0)) for k in ("under-diluted", "at D*",
                                                           "over-diluted"))])
        worst += [(row["fraction"], points["artifact"], row) for row in points["scenarios"]]
    worst_rows = [[f"{fraction:.3f}", f"{row['member']}, data seed {row['data_seed']}, state "
                   f"{row['state']}", f"{row['dilution_of_best']:.3f}",
                   f"{row['at_upper_edge']:.0%}", f"{row['d_hi_of_washout']:.3f}"]
                  for fraction, _, row in sorted(worst, key=lambda item: item[0])[:5]]
    return "\n".join([
        *markdown_table(["study", "variant", "scenarios", "short of 0.98: under-diluted "
                         "(D < 0.99 D*)", "at D*", "over-diluted (D > 1.01 D*)"], rows), "",
        "The five worst scenarios:", "",
        *markdown_table(["of the best constant input", "scenario", "mean D over the window "
                         "(of D*)", "at the box's upper edge", "upper edge (of washout)"],
                        worst_rows)]) + "\n" + note(*OPERATING_POINTS)


SECTIONS = {
    "reproduce-plant-family": lambda: reproduce(
        "docs/results/chemostat_family_choosing.json",
        "docs/results/chemostat_family_held_out.json",
        "docs/results/chemostat_family_held_out_20.json",
        "docs/results/chemostat_family_choosing_levers.json",
        "docs/results/chemostat_family_held_out_20_rounds.json",
        "docs/results/chemostat_family_held_out_20_perfect_model.json", *OPERATING_POINTS,
        "docs/results/van_de_vusse_study.json"),
    "family-choosing": lambda: family_study("choosing"),
    "family-held-out": lambda: family_study("held-out"),
    "family-held-out-20": lambda: family_study("held-out-20"),
    "family-choosing-levers": lambda: family_comparison("choosing-levers"),
    "family-operating-points": operating_points_table,
    "family-held-out-20-rounds": lambda: family_seed_comparison("held-out-20-rounds"),
    "family-rounds-effect": lambda: rounds_effect(
        "choosing-levers", "deploy all rows", "deploy all rows, 3 rounds on check runs"),
}
