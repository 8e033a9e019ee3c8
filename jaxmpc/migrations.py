"""Every format migration of what jaxmpc writes, in one place: each reads a record of an
earlier format and returns it in today's keys, describing what ran.

* [`upgrade_config`][jaxmpc.migrations.upgrade_config] - a config table of config format 1 (runs and studies before
  ``[iterate.check]`` and ``[learning] split``);
* [`upgrade_round`][jaxmpc.migrations.upgrade_round] - a round of iterative learning recorded before the check states
  were named for what they are (``held_out_*``);
* [`upgrade_run`][jaxmpc.migrations.upgrade_run] - a run's ``metrics.json`` (config format 1; no ``reference_metric``
  before metrics by value; no ``search`` in words);
* [`upgrade_study`][jaxmpc.migrations.upgrade_study] - a study summary of study format 1 (format-1 configs and rounds);
* [`upgrade_controller_header`][jaxmpc.migrations.upgrade_controller_header] - a saved controller's header (``controller.npz``) of
  format version 3 (cost identification, before the method was named).

Standard library only.
"""

from __future__ import annotations

import copy

__all__ = ["CONTROLLER_FORMAT_VERSION", "CONTROLLER_READS", "STUDY_FORMAT",
           "upgrade_config", "upgrade_controller_header", "upgrade_round", "upgrade_run",
           "upgrade_study"]

#: The study summary's format. 2: configs of format 2 (``[iterate.check]``, ``[learning]
#: split``), check-run names.
STUDY_FORMAT = 2

#: A saved controller's header. 3: settings as features / profile / search; surrogate kinds
#: by name. 4: the method named (``"method"``); learned-dynamics and model controllers.
CONTROLLER_FORMAT_VERSION = 4
#: The versions [`upgrade_controller_header`][jaxmpc.migrations.upgrade_controller_header] reads.
CONTROLLER_READS = (3, 4)

#: Config format 1: its ``[iterate]`` keys of the check runs -> their ``[iterate.check]`` keys.
_FORMAT_1_CHECK_KEYS = {"check_states": "n_states", "check_seed": "seed",
                        "check_t_final": "t_final", "candidates": "candidates",
                        "pool_dropped_windows": "pool_dropped_windows",
                        "learn_from_checks": "learn_from_checks"}

#: A round's keys before the check states were named for what they are.
_FORMAT_1_ROUND_KEYS = {"held_out_before": "check_before", "held_out_after": "check_after"}


def upgrade_config(data: dict) -> dict:
    """A config table recorded in format 1, in today's keys: ``[iterate] keep_if_not_worse =
    true`` and its ``check_*`` keys become the table ``[iterate.check]`` (dropped with
    ``keep_if_not_worse = false``, when they did nothing), the same in the study's dotted
    variant overrides, and ``[learning] split = "shuffled_windows"`` (format 1's only split)
    unless set. A table of today's format comes back equal."""
    data = copy.deepcopy(data)
    iterate = data.get("iterate", {})
    legacy = {k: iterate.pop(k) for k in list(iterate) if k in _FORMAT_1_CHECK_KEYS}
    if iterate.pop("keep_if_not_worse", False):
        iterate["check"] = {_FORMAT_1_CHECK_KEYS[k]: v for k, v in legacy.items()}
    data.setdefault("learning", {}).setdefault("split", "shuffled_windows")
    for name, overrides in data.get("study", {}).get("variants", {}).items():
        upgraded = {}
        for parameter, value in overrides.items():
            section, _, key = parameter.partition(".")
            if section == "iterate" and key in _FORMAT_1_CHECK_KEYS:
                upgraded[f"iterate.check.{_FORMAT_1_CHECK_KEYS[key]}"] = value
            elif parameter != "iterate.keep_if_not_worse":
                upgraded[parameter] = value
        data["study"]["variants"][name] = upgraded
    return data


def upgrade_round(record: dict) -> dict:
    """A round's record ([`jaxmpc.results.RoundRecord`][jaxmpc.results.RoundRecord]) in today's keys."""
    record = {_FORMAT_1_ROUND_KEYS.get(k, k): v for k, v in record.items()}
    record["candidates"] = [{("check" if k == "held_out" else k): v for k, v in c.items()}
                            for c in record.get("candidates", ())]
    return record


def upgrade_run(metrics: dict) -> dict:
    """A run's metrics ([`jaxmpc.results.RunMetrics`][jaxmpc.results.RunMetrics]) in today's keys."""
    metrics = dict(metrics)
    metrics.setdefault("reference_metric", "mean_y")  # before metrics by value
    metrics.setdefault("search", None)
    if "data" in metrics and "iterate_rounds" in metrics["data"]:
        metrics["data"] = {**metrics["data"], "iterate_rounds": [
            upgrade_round(r) for r in metrics["data"]["iterate_rounds"]]}
    return metrics


def upgrade_study(summary: dict) -> dict:
    """A study summary ([`jaxmpc.results.StudySummary`][jaxmpc.results.StudySummary]) in today's format: a format-1
    summary's config in format-2 keys and its rounds in today's names."""
    summary = dict(summary)
    if summary.get("format", 1) < 2:
        summary["config"] = upgrade_config(summary["config"])
        variants = {}
        for name, variant in summary["variants"].items():
            seeds = [{**seed, "rounds": [upgrade_round(r) for r in seed.get("rounds", ())]}
                     for seed in variant["seeds"]]
            variants[name] = {**variant, "seeds": seeds}
        summary["variants"] = variants
        summary["format"] = STUDY_FORMAT
    return summary


def upgrade_controller_header(header: dict) -> dict:
    """A saved controller's header in today's version: a version-3 file is a
    cost-identification controller. Another version is left as it is (the reader refuses
    it, naming the versions it reads)."""
    header = dict(header)
    if header.get("format_version") == 3:
        header.setdefault("method", "cost_identification")
        header["format_version"] = CONTROLLER_FORMAT_VERSION
    return header
