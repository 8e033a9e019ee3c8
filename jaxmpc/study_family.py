"""A study over a family of plants (``[study.family]``): defaults judged on plants nobody
tuned them for, not on the one they were built on.

Each member of the family is a table of ``[plant.options]`` (its kinetics and input box); a
study with a family runs every variant on every member (variants x members x data seeds x
initial states), as variants named ``"<variant> | <member>"``, and reports each member
against its own reference (the spec's, e.g. the chemostat's best constant productivity):
per member the mean over the seeds and the worst seed and run, over the family the mean,
the worst member and the worst run, all as fractions of the member's reference.
"""

from __future__ import annotations

import numpy as np

from jaxmpc.config import ExperimentConfig, config_from_dict

__all__ = ["chosen_runs", "family_config", "family_summary", "MEMBER_SEPARATOR"]

MEMBER_SEPARATOR = " | "


def chosen_runs(config: ExperimentConfig, variants=None, data_seeds=None,
                ) -> tuple[ExperimentConfig, dict | None]:
    """The study a command asks for: ``config`` with ``data_seeds`` (if given) as its
    ``[study] data_seeds`` and its family's members crossed with its variants
    ([`family_config`][jaxmpc.study_family.family_config]), and the family's record.

    Judged from the config alone, without JAX: the command line refuses a bad choice before
    JAX is imported.

    Raises:
        ValueError: a data seed that does not hold (``data_seeds``), or a name of
            ``variants`` that is not a variant of the study (``variants``).
    """
    if data_seeds:
        try:
            config = config.with_value("study.data_seeds", list(data_seeds))
        except ValueError as err:
            raise ValueError(f"data_seeds: {err}") from err
    config, family = family_config(config)  # a family: its members are variants
    unknown = sorted(set(variants or ()) - set(config.study.variants))
    if unknown:
        raise ValueError(f"variants: no such variant(s) in [study]: {unknown}")
    return config, family


def family_config(config: ExperimentConfig) -> tuple[ExperimentConfig, dict | None]:
    """``config`` with its variants crossed with its family's members (and no family left),
    and the family's record: ``{"kind", "n_members", "seed", "members": {member: options},
    "runs": {expanded variant: [variant, member]}}``; ``(config, None)`` without a family.

    Raises:
        ValueError: the family's kind is not the config's ``[plant] name``, or a member's
            option is also set by a variant.
    """
    family = config.study.family
    if family is None:
        return config, None
    if config.plant.name != family.kind:
        raise ValueError(f"study.family.kind = {family.kind!r} draws members of the built-in "
                         f"plant {family.kind!r}; the config's [plant] name is "
                         f"{config.plant.name or config.plant.factory!r}")
    members = family.members()
    variants, runs = {}, {}
    for name, overrides in config.study.variants.items():
        for member, options in members.items():
            member_overrides = {f"plant.options.{k}": v for k, v in options.items()}
            clash = sorted(set(member_overrides) & set(overrides))
            if clash:
                raise ValueError(f"study.variants.{name} sets {clash}, which the family's "
                                 f"members set")
            expanded = f"{name}{MEMBER_SEPARATOR}{member}"
            variants[expanded] = {**overrides, **member_overrides}
            runs[expanded] = [name, member]
    record = {"kind": family.kind, "n_members": family.n_members, "seed": family.seed,
              "members": members, "runs": runs}
    table = config.to_dict()
    table["study"].pop("family")
    table["study"]["variants"] = variants
    return config_from_dict(table, config.base_dir), record


def family_summary(summary: dict, family: dict) -> dict:
    """Per variant of the config (before the crossing): per member its reference (the spec's
    ``summary["reference"]`` value), each data seed's mean over the states (a *run*), their
    mean, the worst run and the worst scenario, each as a fraction of that reference; and
    over the family the mean, the worst member (by its mean) and the worst run."""
    headline, reference_name = summary["headline"], summary["reference"]
    result = {}
    for expanded, (variant, member) in family["runs"].items():
        row = summary["variants"][expanded]
        reference = row["references"][reference_name]
        runs = [seed["mean"][headline] / reference for seed in row["seeds"]]
        result.setdefault(variant, {"members": {}})["members"][member] = {
            "reference": reference, "runs": runs, "mean": float(np.mean(runs)),
            "worst_seed": float(min(runs)),
            "worst_scenario": row["worst_scenario"] / reference,
            "n_collapsed": row["n_collapsed"]}
    for variant in result.values():
        members = variant["members"]
        means = {m: r["mean"] for m, r in members.items()}
        worst_member = min(means, key=means.get)
        runs = [f for r in members.values() for f in r["runs"]]
        variant["over_family"] = {
            "mean": float(np.mean(list(means.values()))),
            "worst_member": worst_member, "worst_member_mean": means[worst_member],
            "worst_run": float(min(runs)),
            "worst_scenario": float(min(r["worst_scenario"] for r in members.values())),
            "members_at_least_0.98": int(sum(v >= 0.98 for v in means.values())),
            "runs_below_0.95": int(sum(f < 0.95 for f in runs)),
            "n_members": len(members), "n_runs": len(runs)}
    return result
