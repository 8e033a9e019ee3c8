"""Honest and strong (docs/studies/honest-fit.md): a learned cost scored on held-out time and
deployed as a fit on every row, beside the shipped setting."""

from __future__ import annotations

from jaxmpc.diagnostics import window_label
from jaxmpc.report import distribution_table, markdown_table, per_seed_table
from reports.artifacts import load, note, reproduce
from reports.beyond_steady import FAST_SEED_STUDY, comparable

#: mlp_wide as shipped against deploy = "all_rows" with early stopping by time.
MLP_WIDE_DEPLOY = "docs/results/mlp_wide_deploy_study.json"
#: beyond_steady deployed on every row, each fit judged by check runs of its own.
DEPLOY_JUDGED = "docs/results/beyond_steady_deploy_study.json"
#: beyond_steady deployed on every row within the plant budget (judge_deployed = false).
DEPLOY_WITHIN_BUDGET = "docs/results/beyond_steady_deploy_unjudged_study.json"
#: The confirmation of deploy = "all_rows" within the plant budget on unchosen seeds.
DEPLOY_CONFIRM = "docs/results/beyond_steady_deploy_confirm_study.json"
#: The same pair on five more seeds that no choice looked at, run side by side.
DEPLOY_22_26 = "docs/results/beyond_steady_deploy_22_26_study.json"
#: The MLP path's levers under the honest fit, chosen on data seeds 4-6: the support penalty
#: and rounds on check runs (mlp_wide), how to spend more check runs (mlp_wide), and the
#: rounds on mlp_dof4.
MLP_WIDE_LEVERS = "docs/results/mlp_wide_levers_study.json"
MLP_WIDE_ROUNDS_LEVERS = "docs/results/mlp_wide_rounds_levers_study.json"
MLP_DOF4_LEVERS = "docs/results/mlp_dof4_levers_study.json"
MLP_DOF4_ROUNDS_LEVERS = "docs/results/mlp_dof4_rounds_levers_study.json"
MLP_DOF4_MORE_ROUNDS = "docs/results/mlp_dof4_more_rounds_study.json"
#: Check runs from start-up states, on the choosing seeds 4-6.
MLP_WIDE_STARTUP = "docs/results/mlp_wide_startup_checks_study.json"
MLP_DOF4_STARTUP = "docs/results/mlp_dof4_startup_checks_study.json"
#: Check runs of the whole box and of the start-up box together ([iterate.check]
#: startup_states), beside mlp_wide as shipped, on the choosing seeds 4-6.
MLP_WIDE_MIXED = "docs/results/mlp_wide_mixed_checks_study.json"
#: mlp_dof2 as shipped on the confirmations' data seeds and states (issue 39, item 5).
MLP_DOF2_REJUDGE = "docs/results/mlp_dof2_rejudge_study.json"
#: Their confirmations, on data seeds 1-3 and 20-22 and states nobody chose on.
MLP_WIDE_CONFIRM = "docs/results/mlp_wide_confirm_study.json"
#: The variant of mlp_wide's confirmation that studies/surrogates/mlp_wide.toml ships.
MLP_WIDE_SHIPPED = "honest fit, 3 rounds on 9 check runs"
MLP_DOF4_CONFIRM = "docs/results/mlp_dof4_confirm_study.json"
#: chemostat_mimo as shipped on three data seeds (issue 39, item 5), and its one-seed figure.
CHEMOSTAT_MIMO_SEEDS = "docs/results/chemostat_mimo_seeds.json"
CHEMOSTAT_MIMO_ONE_SEED = "docs/results/chemostat_mimo.json"
#: The chemostat family's lever (three rounds that learn from their check runs, the deployed
#: fit on every row) on chemostat_mimo: on the choosing seeds 1-3, then, as shipped and with
#: the lever, on the held-out seeds 4-6 named before either ran.
CHEMOSTAT_MIMO_ROUNDS = "docs/results/chemostat_mimo_seeds_rounds.json"
CHEMOSTAT_MIMO_CONFIRM = "docs/results/chemostat_mimo_seeds_confirm.json"
CHEMOSTAT_MIMO_ROUNDS_CONFIRM = "docs/results/chemostat_mimo_seeds_rounds_confirm.json"
#: The same rounds with the fit on every row judged by check runs of its own
#: (``judge_deployed = true``): choosing seeds 1-6, then held-out seeds 7-9 with the shipped
#: setting beside it there.
CHEMOSTAT_MIMO_JUDGED = "docs/results/chemostat_mimo_seeds_judged.json"
CHEMOSTAT_MIMO_JUDGED_4_6 = "docs/results/chemostat_mimo_seeds_judged_4_6.json"
CHEMOSTAT_MIMO_SHIPPED_7_9 = "docs/results/chemostat_mimo_seeds_7_9.json"
CHEMOSTAT_MIMO_JUDGED_CONFIRM = "docs/results/chemostat_mimo_seeds_judged_confirm.json"


def chemostat_seeds(path: str = CHEMOSTAT_MIMO_SEEDS,
                    one_seed: str = CHEMOSTAT_MIMO_ONE_SEED) -> str:
    """A chemostat case over data seeds (``examples/chemostat.py --data-seeds``) against its
    best constant input, beside the one-seed run the results table shows."""
    seeds, before = load(path), load(one_seed)
    start, end = seeds["window"]
    lines = [f"| run | data seed | value over [{start:g}, {end:g}] (mean over states) | of the "
             f"best constant input | worst scenario, of it | test MAE |", "|---" * 6 + "|"]
    lines.append(f"| one seed (the results table) | the config's | "
                 f"{before['closed_loop_mean_value']:.4f} | "
                 f"{before['ratio_to_best_constant']:.3f} | "
                 f"{before['closed_loop_worst_value'] / before['best_constant_value']:.3f} | "
                 f"{before['surrogate']['test_mae']:.3g} |")
    for row in seeds["per_seed"]:
        lines.append(f"| over seeds | {row['data_seed']} | {row['mean_value']:.4f} | "
                     f"{row['ratio_to_best_constant']:.3f} | {row['worst_scenario_ratio']:.3f} "
                     f"| {row['test_mae']:.3g} |")
    u = ", ".join(f"{c:.3f}" for c in seeds["best_constant_input"])
    return ("\n".join(lines)
            + f"\n\nOver the {len(seeds['per_seed'])} seeds: **{seeds['mean_ratio']:.3f}** of "
              f"the best constant input on the mean, worst seed {seeds['worst_seed_ratio']:.3f}, "
              f"worst scenario {seeds['worst_scenario_ratio']:.3f}. The best constant input "
              f"({u}) gives {seeds['best_constant_value']:.4f}, searched on the true plant "
              f"from the same {len(seeds['initial_states'])} initial states."
            + note(path, one_seed))


#: The rules a lever is judged by on a set of seeds, each named before its runs: ``(shipped
#: summary, lever summary) -> holds``.
LEVER_RULES = {
    # the lever's mean over seeds and its worst seed no lower than the shipped setting's
    "no lower": lambda shipped, lever: (lever["mean_ratio"] >= shipped["mean_ratio"] and
                                        lever["worst_seed_ratio"] >= shipped["worst_seed_ratio"]),
    # every seed of the lever at 0.98 of the best constant input or more
    "every seed 0.98": lambda shipped, lever: lever["worst_seed_ratio"] >= 0.98,
}
LEVER_RULES["no lower, every seed 0.98"] = lambda shipped, lever: (
    LEVER_RULES["no lower"](shipped, lever) and LEVER_RULES["every seed 0.98"](shipped, lever))


def lever_beside_shipped(cases: list[tuple[str, str, str, str]],
                         lever: tuple[str, str] = ("3 rounds on check runs", "the rounds")) -> str:
    """Per data seed, a chemostat case as shipped beside a lever (each a summary over seeds of
    ``examples/chemostat.py --data-seeds``), for each ``(kind of seeds, shipped path, lever
    path, rule)``: the fraction of the best constant input on the mean over states and on the
    worst scenario, and each set's verdict by its rule (a name of
    [`LEVER_RULES`][reports.honest_fit.LEVER_RULES], named before its runs). ``lever``: the
    lever's column title and its name in the verdicts."""
    column, name = lever
    rows, verdicts, paths = [], [], []
    for kind, shipped_path, lever_path, rule in cases:
        shipped, lever = load(shipped_path), load(lever_path)
        paths += [shipped_path, lever_path]
        if shipped["initial_states"] != lever["initial_states"] or (
                [r["data_seed"] for r in shipped["per_seed"]]
                != [r["data_seed"] for r in lever["per_seed"]]):
            raise ValueError(f"{shipped_path} and {lever_path} ran other seeds or states")
        for old, new in zip(shipped["per_seed"], lever["per_seed"]):
            rows.append([str(old["data_seed"]), kind,
                         f"{old['ratio_to_best_constant']:.3f} / {old['worst_scenario_ratio']:.3f}",
                         f"{new['ratio_to_best_constant']:.3f} / {new['worst_scenario_ratio']:.3f}",
                         f"{old['test_mae']:.3g} / {new['test_mae']:.3g}"])
        holds = LEVER_RULES[rule](shipped, lever)
        verdicts.append(
            f"- {kind} seeds: shipped {shipped['mean_ratio']:.3f} on the mean over seeds (worst "
            f"seed {shipped['worst_seed_ratio']:.3f}, worst scenario "
            f"{shipped['worst_scenario_ratio']:.3f}); with {name} {lever['mean_ratio']:.3f} "
            f"(worst seed {lever['worst_seed_ratio']:.3f}, worst scenario "
            f"{lever['worst_scenario_ratio']:.3f}): the rule "
            + ("**holds**." if holds else "**does not hold**."))
    table = markdown_table(["data seed", "seeds", "shipped: of the best constant input, mean / "
                            "worst scenario", f"{column}: mean / worst scenario",
                            "test MAE, shipped / lever"], rows)
    return "\n".join(table) + "\n\n" + "\n".join(verdicts) + note(*paths)


def deploy_beside_shipped(path: str, shipped_path: str, shipped_variant: str) -> str:
    """Per data seed of the study at ``path``: the shipped setting's mean and worst state
    (from the study at ``shipped_path``, the same states and windows) beside the deployed
    variant's, with the scenarios below the steady optimum and the plant samples."""
    new, old = load(path), load(shipped_path)
    headline, steady = comparable([new, old], "deploy_beside_shipped")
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
    return "\n".join(lines) + note(path, shipped_path, commands_of=(path,))


def both_tables(path: str) -> str:
    """A study's distribution and per-seed tables, one source line under both."""
    summary = load(path)
    return distribution_table(summary) + "\n\n" + per_seed_table(summary) + note(path)


SECTIONS = {
    "reproduce-honest-fit": lambda: reproduce(MLP_WIDE_DEPLOY, MLP_WIDE_LEVERS,
                                              MLP_WIDE_ROUNDS_LEVERS, MLP_DOF4_LEVERS,
                                              MLP_DOF4_ROUNDS_LEVERS, MLP_DOF4_MORE_ROUNDS,
                                              MLP_WIDE_CONFIRM, MLP_DOF4_CONFIRM,
                                              MLP_WIDE_STARTUP, MLP_DOF4_STARTUP,
                                              MLP_WIDE_MIXED, MLP_DOF2_REJUDGE,
                                              DEPLOY_JUDGED, DEPLOY_WITHIN_BUDGET,
                                              DEPLOY_CONFIRM, DEPLOY_22_26, FAST_SEED_STUDY,
                                              CHEMOSTAT_MIMO_SEEDS, CHEMOSTAT_MIMO_ROUNDS,
                                              CHEMOSTAT_MIMO_CONFIRM,
                                              CHEMOSTAT_MIMO_ROUNDS_CONFIRM),
    "honest-fit-beyond-steady": lambda: deploy_beside_shipped(DEPLOY_JUDGED, FAST_SEED_STUDY,
                                                              "fast seed"),
    "honest-fit-beyond-steady-budget": lambda: deploy_beside_shipped(
        DEPLOY_WITHIN_BUDGET, FAST_SEED_STUDY, "fast seed"),
    "honest-fit-confirm": lambda: both_tables(DEPLOY_CONFIRM),
    "honest-fit-confirm-22-26": lambda: both_tables(DEPLOY_22_26),
    "honest-fit-mlp-wide": lambda: both_tables(MLP_WIDE_DEPLOY),
    "honest-fit-mlp-wide-levers": lambda: both_tables(MLP_WIDE_LEVERS),
    "honest-fit-mlp-wide-rounds-levers": lambda: both_tables(MLP_WIDE_ROUNDS_LEVERS),
    "honest-fit-mlp-dof4-levers": lambda: both_tables(MLP_DOF4_LEVERS),
    "honest-fit-mlp-dof4-rounds-levers": lambda: both_tables(MLP_DOF4_ROUNDS_LEVERS),
    "honest-fit-mlp-dof4-more-rounds": lambda: both_tables(MLP_DOF4_MORE_ROUNDS),
    "honest-fit-mlp-wide-confirm": lambda: both_tables(MLP_WIDE_CONFIRM),
    "honest-fit-mlp-dof4-confirm": lambda: both_tables(MLP_DOF4_CONFIRM),
    "honest-fit-mlp-startup": lambda: both_tables(MLP_WIDE_STARTUP) + "\n\n" + both_tables(
        MLP_DOF4_STARTUP),
    "honest-fit-mlp-mixed": lambda: both_tables(MLP_WIDE_MIXED),
    "honest-fit-mlp-dof2-rejudge": lambda: both_tables(MLP_DOF2_REJUDGE),
    "honest-fit-chemostat-mimo-seeds": chemostat_seeds,
    "honest-fit-chemostat-mimo-rounds": lambda: lever_beside_shipped(
        [("choosing", CHEMOSTAT_MIMO_SEEDS, CHEMOSTAT_MIMO_ROUNDS, "no lower"),
         ("held out", CHEMOSTAT_MIMO_CONFIRM, CHEMOSTAT_MIMO_ROUNDS_CONFIRM,
          "no lower, every seed 0.98")]),
    "honest-fit-chemostat-mimo-judged": lambda: lever_beside_shipped(
        [("choosing", CHEMOSTAT_MIMO_SEEDS, CHEMOSTAT_MIMO_JUDGED, "every seed 0.98"),
         ("choosing", CHEMOSTAT_MIMO_CONFIRM, CHEMOSTAT_MIMO_JUDGED_4_6, "every seed 0.98"),
         ("held out", CHEMOSTAT_MIMO_SHIPPED_7_9, CHEMOSTAT_MIMO_JUDGED_CONFIRM,
          "no lower, every seed 0.98")],
        lever=("3 rounds, the deployed fit judged", "the deployed fit judged")),
}
