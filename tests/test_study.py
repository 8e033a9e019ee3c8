"""The study layer: a setting over data seeds x initial states, with resume and early checks."""

import json

import numpy as np
import pytest

from jaxmpc.cli import main
from jaxmpc.config import config_from_dict
from jaxmpc.study import (complete_variants, earlier_variants, run_study, seeded_config,
                          study_setups)

TINY_STUDY = {
    "name": "tiny_study",
    "plant": {"name": "cstr", "options": {"integrator": "tsit5"}},
    "excitation": {"n_samples": 2500, "max_duration": 20},
    "features": {"horizon": 20},
    "surrogate": {"kind": "forest", "forest": {"n_estimators": 4, "max_leaf_nodes": 100}},
    "controller": {"profile": {"knots": [0, 4]}, "search": {"n_iterations": 5}},
    "study": {"data_seeds": [3, 4], "n_random_states": 2, "state_seed": 5, "spec_states": False,
              "t_final": 1.6, "windows": [[0.4, 1.6], [1.0, 1.6]],
              "variants": {"shipped": {}, "one tree": {"surrogate.forest.n_estimators": 1}}},
}


def test_seeded_config_sets_every_data_seed_and_the_study_scenarios():
    config = config_from_dict(TINY_STUDY)
    run = seeded_config(config, 3)
    assert run.excitation.seed == 3 and run.learning.split_seed == 3
    assert run.surrogate.settings.seed == 3
    assert run.iterate.seed == config.iterate.seed + 3000
    assert run.closed_loop.t_final == 1.6 and run.closed_loop.n_random_states == 2
    assert run.closed_loop.state_seed == 5
    assert run.closed_loop.windows == ((0.4, 1.6), (1.0, 1.6))
    assert run.study.data_seeds == ()  # a run is not a study
    # The states come from the state seed alone: other run seeds, the same states.
    from jaxmpc.pipeline import prepare

    spec = prepare(run).spec
    other = run.with_value("closed_loop.seed", 99)
    np.testing.assert_array_equal(run.closed_loop.scenario_states(spec),
                                  other.closed_loop.scenario_states(spec))
    with_spec = seeded_config(config.with_value("study.spec_states", True), 3)
    assert len(with_spec.closed_loop.scenario_states(spec)) == 9 + 2


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_tiny_study_reports_per_seed_and_over_seeds_and_resumes(tmp_path, capsys):
    config = config_from_dict(TINY_STUDY)
    summary = run_study(config, tmp_path / "study", progress=False)
    on_disk = json.loads((tmp_path / "study" / "study.json").read_text())
    assert on_disk == summary
    assert summary["headline"] == "mean_y_1_1.6" and summary["n_states"] == 2
    import jax

    assert summary["packages"]["jax"] == jax.__version__  # which install measured it
    for name in ("shipped", "one tree"):
        variant = summary["variants"][name]
        assert [s["data_seed"] for s in variant["seeds"]] == [3, 4]
        for s in variant["seeds"]:
            metrics = json.loads((tmp_path / "study" / name.replace(" ", "_")
                                  / f"seed_{s['data_seed']}" / "metrics.json").read_text())
            headline = [row["mean_y_1_1.6"] for row in metrics["per_state"]]
            assert s["mean"]["mean_y_1_1.6"] == pytest.approx(np.mean(headline), rel=1e-12)
            assert s["worst"]["mean_y_1_1.6"] == min(headline)
            assert s["plant_samples"] == 2500
            assert s["rounds"] == []  # no iterative learning in this study
            assert s["n_collapsed"] == sum(h < 0.5 * 0.0846 for h in headline)
            assert metrics["config"]["excitation"]["seed"] == s["data_seed"]
        means = [s["mean"]["mean_y_1_1.6"] for s in variant["seeds"]]
        over = variant["over_seeds"]["mean_y_1_1.6"]
        assert over["mean"] == pytest.approx(np.mean(means), rel=1e-12)
        assert over["worst"] == min(means) and over["spread"] == pytest.approx(np.ptp(means))
    # Different data seeds give different data, so different fits (the tiny closed loops
    # may still end at the same bounds of the box).
    seeds = summary["variants"]["shipped"]["seeds"]
    assert seeds[0]["test_mae"] != seeds[1]["test_mae"]
    assert "over seeds" in (tmp_path / "study" / "study.md").read_text()
    assert (tmp_path / "study" / "study.png").stat().st_size > 1000
    # A rerun reuses every complete run: same summary, no pipeline run.
    again = run_study(config, tmp_path / "study", progress=True, plots=False)
    assert "study: " not in capsys.readouterr().out
    assert again["variants"] == summary["variants"]
    # A seed's iterative rounds are summarised with it (what ran, what the gate kept).
    from jaxmpc.study import summarise_study

    runs = {(name, seed): json.loads((tmp_path / "study" / name.replace(" ", "_")
                                      / f"seed_{seed}" / "metrics.json").read_text())
            for name in ("shipped", "one tree") for seed in (3, 4)}
    # (A record as an earlier version wrote it: its held_out_* names are read as check_*.)
    runs["shipped", 4]["data"]["iterate_rounds"] = [
        {"round": 1, "kept": False, "held_out_before": 0.09, "held_out_after": 0.05,
         "plant_samples": 300, "windows_added": 30, "test_mae": 0.002}]
    rounds = summarise_study(config, runs)["variants"]["shipped"]["seeds"][1]["rounds"]
    assert rounds == [{"round": 1, "kept": False, "check_before": 0.09, "check_after": 0.05,
                       "check_states_held_out": None, "plant_samples": 300, "test_mae": 0.002,
                       "candidates": [], "chosen": None}]
    # What a rerun would reuse, per variant: every seed complete, with the same config.
    assert complete_variants(config, tmp_path / "study") == ["shipped", "one tree"]
    (tmp_path / "study" / "one_tree" / "seed_4" / "metrics.json").unlink()
    assert complete_variants(config, tmp_path / "study") == ["shipped"]
    other = config.with_value("excitation.n_samples", 2400)
    assert complete_variants(other, tmp_path / "study") == []
    # An earlier summary's variants are reused only where the config would run them exactly:
    # a grown study keeps them, a changed override or any other setting does not.
    assert list(earlier_variants(config, summary)) == ["shipped", "one tree"]
    variants = TINY_STUDY["study"]["variants"]
    grown = config.with_value("study.variants", {**variants, "two": {"features.horizon": 10}})
    assert list(earlier_variants(grown, summary)) == ["shipped", "one tree"]
    changed = config.with_value("study.variants", {**variants, "one tree": {
        "surrogate.forest.n_estimators": 2}})
    assert list(earlier_variants(changed, summary)) == ["shipped"]
    assert earlier_variants(other, summary) == {}
    assert earlier_variants(config, dict(summary, format=0)) == {}


def test_bad_study_configs_fail_before_any_run(tmp_path):
    bad_variant = dict(TINY_STUDY, study=dict(TINY_STUDY["study"],
                                              variants={"x": {"surrogate.forest.bogus": 1}}))
    with pytest.raises(ValueError, match="study.variants.x.*bogus"):
        study_setups(config_from_dict(bad_variant))
    with pytest.raises(ValueError, match="windows"):
        config_from_dict(dict(TINY_STUDY, study=dict(TINY_STUDY["study"],
                                                     windows=[[0.0, 5.0]])))
    with pytest.raises(ValueError, match="data_seeds must be distinct"):
        config_from_dict(dict(TINY_STUDY, study=dict(TINY_STUDY["study"], data_seeds=[1, 1])))
    with pytest.raises(ValueError, match="reference"):
        study_setups(config_from_dict(dict(TINY_STUDY, study=dict(TINY_STUDY["study"],
                                                                  reference="nope"))))
    with pytest.raises(ValueError, match="no \\[study\\]"):
        study_setups(config_from_dict({k: v for k, v in TINY_STUDY.items() if k != "study"}))
    path = tmp_path / "bad.toml"
    path.write_text('[study]\ndata_seeds = [0]\n[study.variants.x]\n"controller.nope" = 1\n')
    assert main(["study", str(path), "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


def test_an_unknown_variant_is_refused_before_any_run_is_prepared(tmp_path, monkeypatch):
    import jaxmpc.study

    monkeypatch.setattr(jaxmpc.study, "prepare", lambda *a: pytest.fail("a run was prepared"))
    with pytest.raises(ValueError, match=r"variants: no such variant\(s\) in \[study\]: \['nope'\]"):
        jaxmpc.study.study(config_from_dict(TINY_STUDY), tmp_path / "out", variants=["nope"])
    assert not (tmp_path / "out").exists()


def test_regimes_reads_each_loops_mean_costs_and_input_period():
    from jaxmpc.diagnostics import regimes

    tau, n = 0.02, 1000
    times = np.arange(n) * tau
    pulse = (np.arange(n) % 100 < 15).astype(float) * 0.45       # period 100 samples
    chatter = np.where(np.arange(n) % 5 < 2, 0.26, 0.05)          # period 5 samples
    u = np.stack([pulse, chatter, np.full(n, 0.1)])[:, :, None]
    y = np.stack([np.full(n, 0.097), np.full(n, 0.076), np.where(times < 10, 0.0, 0.085)])
    predicted = np.stack([np.full(n, -0.143), np.full(n, -0.119), np.full(n, -0.1)])
    realised = predicted + 0.02
    realised[:, -100:] = np.nan  # the last horizon's realised cost is not known yet
    rows = regimes(y[:, :, None], u, predicted, realised, tau, (10.0, 20.0))
    assert [r["input_period_samples"] for r in rows] == [100.0, 5.0, 0.0]
    assert rows[0]["input_period"] == pytest.approx(2.0)
    assert [r["mean_y"] for r in rows] == pytest.approx([0.097, 0.076, 0.085])
    assert [r["predicted_cost"] for r in rows] == pytest.approx([-0.143, -0.119, -0.1])
    assert [r["realised_cost"] for r in rows] == pytest.approx([-0.123, -0.099, -0.08])


def test_a_study_says_each_run_as_it_completes(tmp_path, capsys):
    one = dict(TINY_STUDY, study=dict(TINY_STUDY["study"], variants={"shipped": {}}))
    summary = run_study(config_from_dict(one), tmp_path / "study", progress=True, plots=False)
    done = [line for line in capsys.readouterr().out.splitlines() if " done: " in line]
    seeds = summary["variants"]["shipped"]["seeds"]
    assert len(done) == 2
    for k, (line, seed) in enumerate(zip(done, seeds), start=1):
        assert line.startswith(f"study: shipped, data seed {seed['data_seed']} done: mean_y "
                               f"over [1, 1.6] ")
        assert f"({k}/2 runs, " in line and "s left)" in line
        assert f"{seed['mean']['mean_y_1_1.6']:.4g}" in line
