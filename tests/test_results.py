"""The typed records: every committed artifact loads, in today's format, and round-trips."""

import json
from pathlib import Path

import pytest

from jaxmpc.migrations import STUDY_FORMAT
from jaxmpc.results import RoundRecord, RunMetrics, StudySummary

ROOT = Path(__file__).resolve().parent.parent
STUDIES = sorted(p for p in (ROOT / "docs" / "results").glob("*.json")
                 if {"variants", "headline"} <= set(json.loads(p.read_text())))
RUNS = sorted((ROOT / "docs" / "results").glob("configs*/mlp_*.json")) + sorted(
    (ROOT / "docs" / "results" / "configs").glob("paper_*.json"))


def test_there_are_artifacts_of_both_kinds():
    assert len(STUDIES) >= 25 and len(RUNS) >= 8


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.name)
def test_every_study_artifact_loads_in_todays_format(path):
    recorded = json.loads(path.read_text())
    summary = StudySummary.from_json(recorded)
    assert summary.format == STUDY_FORMAT and summary.variants
    assert StudySummary.from_json(summary.to_json()).to_json() == summary.to_json()
    if recorded["format"] == STUDY_FORMAT:  # today's: the record is the file, key for key
        assert list(summary.to_json().items()) == list(recorded.items())
    else:  # format 1: its config in today's keys, the same numbers
        assert "split" in summary.config["learning"]
        assert summary.variants.keys() == recorded["variants"].keys()
        assert summary["headline"] == recorded["headline"]


@pytest.mark.parametrize("path", RUNS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_run_artifact_loads(path):
    recorded = json.loads(path.read_text())
    metrics = RunMetrics.from_json(recorded)
    assert metrics.average == recorded["average"] and metrics["per_state"] == recorded["per_state"]
    # Recorded before metrics by value: a run judged by its output.
    assert metrics.reference_metric == recorded.get("reference_metric", "mean_y")
    assert RunMetrics.from_json(metrics.to_json()) == metrics.to_json()


def test_a_record_names_the_keys_it_does_not_know_or_misses():
    recorded = json.loads(RUNS[0].read_text())
    with pytest.raises(ValueError, match=r"unknown keys \['typo'\], missing keys \[\]"):
        RunMetrics.from_json({**recorded, "typo": 1})
    with pytest.raises(ValueError, match=r"missing keys \['average'\]"):
        RunMetrics.from_json({k: v for k, v in recorded.items() if k != "average"})


def test_a_record_is_read_only_and_reads_as_its_json():
    summary = StudySummary.from_json(json.loads(STUDIES[0].read_text()))
    assert dict(summary) == {k: summary[k] for k in summary.to_json()}
    assert "family" not in summary or summary.family is not None  # unset: not a key
    with pytest.raises(KeyError):
        summary["nope"]
    with pytest.raises(AttributeError):
        summary.name = "other"
    assert summary.replace(name="other").name == "other" and summary.name != "other"


def test_a_round_of_study_format_1_reads_in_todays_names():
    old = {"round": 1, "kept": False, "held_out_before": 0.09, "held_out_after": 0.05,
           "plant_samples": 300, "candidates": [{"seed": 0, "held_out": 0.1}]}
    record = RoundRecord.from_json(old)
    assert (record.check_before, record.check_after) == (0.09, 0.05)
    assert record.to_json()["candidates"] == [{"seed": 0, "check": 0.1}]
