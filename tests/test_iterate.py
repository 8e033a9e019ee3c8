"""Iterative learning and its check runs (``[iterate]``, ``[iterate.check]``)."""

import math

import numpy as np
import pytest

import jaxmpc.check_runs as gate
from jaxmpc.settings import CheckSettings
import jaxmpc.iterate as iterate
from jaxmpc.results import RoundRecord
from jaxmpc.config import config_from_dict
from jaxmpc.migrations import upgrade_config
from jaxmpc.pipeline import (
    build_controller,
    collect_data,
    fit_surrogate,
    iterate_learning,
    learn_surrogate,
    prepare,
    run_closed_loop,
)
from test_experiment import TINY, TINY_MLP
from test_plant_family import TINY_FAMILY_STUDY

CHECK = {"n_states": 2, "t_final": 1.5}


def fitted_tiny(config_table):
    setup = prepare(config_from_dict(config_table))
    data = collect_data(setup, progress=False)
    return setup, data, fit_surrogate(data.learning_set, setup, data.split)


def scripted(monkeypatch, qualities, real=False):
    """Replace the check runs' verdicts by ``qualities`` (the real runs too with ``real``);
    returns the list the real checks are appended to."""
    qualities, checked, run_checks = iter(qualities), [], gate.run_checks

    def check(*args, **kwargs):
        if real:
            checked.append(run_checks(*args, **kwargs))
            return checked[-1]._replace(quality=next(qualities))
        return gate.CheckRun(next(qualities), 150)

    monkeypatch.setattr(iterate, "run_checks", check)
    return checked


def recording_fit(monkeypatch):
    """Record every refit's learning set and its ``init``; returns ``(sets, inits, fits)``."""
    sets, inits, fits, real_fit = [], [], [], iterate.fit_surrogate

    def fit(learning_set, setup, split, progress=False, init=None):
        sets.append(learning_set)
        inits.append(init)
        fits.append(real_fit(learning_set, setup, split, progress, init=init))
        return fits[-1]

    monkeypatch.setattr(iterate, "fit_surrogate", fit)
    return sets, inits, fits


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_iterative_learning_adds_the_closed_loop_windows_and_refits():
    from jaxmpc.costs import economic_cost
    from jaxmpc.learning_set import build_learning_set
    from jaxmpc.pipeline_steps import closed_loop_windows

    table = dict(TINY, iterate={"rounds": 1, "n_states": 3, "t_final": 1.0})
    setup, data, fitted = fitted_tiny(table)
    new_data, new_fit = iterate_learning(setup, data, fitted, progress=False)
    n_open_loop = data.learning_set.labels.size
    added = [r.windows_added for r in new_data.rounds]
    # 3 states x 50 samples (warm-up included), each giving 50 - 2 * 20 windows, per round.
    assert added == [3 * 10]
    assert new_data.learning_set.labels.size == n_open_loop + sum(added)
    np.testing.assert_array_equal(new_data.learning_set.features[:n_open_loop],
                                  data.learning_set.features)
    assert new_fit.params is not fitted.params
    # The added windows are exactly those of the recorded first-round closed loop.
    controller = build_controller(setup, fitted)
    result, _, _ = run_closed_loop(setup, controller, fitted.params,
                                   scenario_config=setup.config.iterate.collection(0))
    first = build_learning_set(result.y[0], result.u[0], 20, economic_cost(0.0))
    np.testing.assert_allclose(closed_loop_windows(result, setup).features[:10], first.features)
    np.testing.assert_allclose(new_data.learning_set.labels[n_open_loop:n_open_loop + 10],
                               first.labels)
    info = new_data.info()
    assert [r["round"] for r in info["iterate_rounds"]] == [1]
    assert info["n_windows"] == n_open_loop + sum(added)
    # The refit is scored on the open-loop record's test rows, the same as the first fit's.
    np.testing.assert_array_equal(new_fit.test_true, fitted.test_true)


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_candidates_start_from_the_fit_whose_check_runs_are_best():
    table = dict(TINY, iterate={"rounds": 1, "n_states": 2, "t_final": 1.0,
                                "check": dict(CHECK, candidates=3)})
    setup = prepare(config_from_dict(table))
    data = collect_data(setup, progress=False)
    new_data, new_fit = learn_surrogate(setup, data, progress=False)
    selection, round_1 = new_data.rounds
    # Each candidate is the config's fit with the surrogate seed seed + 1000 j, judged by the
    # same check runs on the plant; the best starts the rounds.
    qualities = []
    for j, judged in enumerate(selection.candidates):
        assert judged["seed"] == 1000 * j
        seeded = setup._replace(config=setup.config.with_value("surrogate.forest.seed",
                                                               1000 * j))
        fitted = fit_surrogate(data.learning_set, seeded, data.split)
        controller = build_controller(setup, fitted)
        qualities.append(gate.run_checks(setup, controller, fitted.params).quality)
    assert [c["check"] for c in selection.candidates] == qualities
    assert selection.chosen == int(np.argmax(qualities))
    assert round_1.check_before == max(qualities)
    assert selection.check_states_held_out and round_1.check_states_held_out
    # The check runs of all candidates are plant samples (3 x 2 states x 75), counted once.
    assert selection.plant_samples == 3 * 150
    assert round_1.plant_samples == 100 + 150
    assert new_data.info()["plant_samples"] == 2500 + 450 + 250


def test_the_check_table_is_the_switch_and_holds_its_own_settings():
    config = config_from_dict(dict(TINY, iterate={"rounds": 1}))
    assert config.iterate.check is None
    config = config_from_dict(dict(TINY, iterate={"rounds": 1, "check": {}}))
    assert config.iterate.check == CheckSettings()
    with pytest.raises(ValueError, match=r"\[iterate.check\] candidates must be an integer"):
        config_from_dict(dict(TINY, iterate={"check": {"candidates": 0}}))
    with pytest.raises(ValueError, match="unknown key.*keep_if_not_worse"):
        config_from_dict(dict(TINY, iterate={"keep_if_not_worse": True}))
    for flag in ("learn_from_checks", "pool_dropped_windows"):
        with pytest.raises(ValueError, match=f"{flag} must be true or false"):
            config_from_dict(dict(TINY, iterate={"rounds": 1, "check": {flag: 1}}))
    # No collection loops only where the check runs are learned from.
    with pytest.raises(ValueError, match="n_states must be an integer >= 1; got 0"):
        config_from_dict(dict(TINY, iterate={"rounds": 1, "n_states": 0}))
    config_from_dict(dict(TINY, iterate={"rounds": 1, "n_states": 0,
                                         "check": {"learn_from_checks": True}}))


def test_start_up_check_runs_join_the_whole_boxs_and_leave_them_as_they_were():
    """``[iterate.check] startup_states``: that many more check runs, drawn in the start-up
    box, beside the same ``n_states`` draws of the whole box (their own random stream)."""
    box = {"state_lo": [0.0, 0.0, 0.05], "state_hi": [0.5, 0.3, 0.4]}
    plain = config_from_dict(dict(TINY, iterate={"rounds": 1, **box, "check": {
        "n_states": 4}})).iterate
    startup = {"n_states": 4, "startup_states": 3, "startup_lo": [0.0, 0.0, 0.05],
               "startup_hi": [0.1, 0.1, 0.4]}
    mixed = config_from_dict(dict(TINY, iterate={"rounds": 1, **box, "check": startup})).iterate
    spec = prepare(config_from_dict(TINY)).spec
    before = plain.check_scenarios().scenario_states(spec)
    after = mixed.check_scenarios().scenario_states(spec)
    assert mixed.check.n_runs == 7 and after.shape == (7, 3)
    np.testing.assert_array_equal(after[3:], before)
    starts = after[:3]
    assert np.all(starts >= [0.0, 0.0, 0.05]) and np.all(starts <= [0.1, 0.1, 0.4])
    assert len(np.unique(starts, axis=0)) == 3
    # The whole box's uniform draws: x1, x2 < 0.1 together about 1 in 15.
    assert not np.all(before[:, :2] < 0.1, axis=1).any()
    # The start-ups are the same for every judged fit: drawn from the check's seed.
    np.testing.assert_array_equal(mixed.check_scenarios().scenario_states(spec), after)


@pytest.mark.parametrize("check, message", [
    ({"startup_states": 2}, r"startup_states = 2 needs startup_lo and startup_hi"),
    ({"startup_states": 2, "startup_lo": [0.1, 0, 0], "startup_hi": [0.0, 0.1, 0.1]},
     r"startup_states = 2 needs .*lo <= hi.*startup_lo=\[0.1, 0.0, 0.0\]"),
    ({"startup_states": -1}, r"startup_states must be an integer >= 0; got -1"),
    ({"startup_states": 1, "startup_lo": [0.0, 0.0], "startup_hi": [0.1, 0.1]},
     r"iterate.check.startup_lo / startup_hi must be a box of the plant's 3 state"),
])
def test_start_up_check_runs_refuse_a_box_that_is_not_one(check, message):
    with pytest.raises(ValueError, match=message):
        prepare(config_from_dict(dict(TINY, iterate={"rounds": 1, "check": check})))


def test_start_ups_judged_apart_score_each_group_of_check_runs_by_its_own_mean():
    """``judge_startups_apart``: the same check runs, scored as two means (the whole box's,
    the start-ups'), whose runs weigh into them as into the one pooled mean."""
    check = {"n_states": 2, "t_final": 1.5, "startup_states": 1,
             "startup_lo": [0.0, 0.0, 0.05], "startup_hi": [0.1, 0.1, 0.4]}
    table = dict(TINY, iterate={"rounds": 1, "check": check})
    setup, _, fitted = fitted_tiny(table)
    controller = build_controller(setup, fitted)
    pooled = gate.run_checks(setup, controller, fitted.params)
    apart_setup = setup._replace(config=setup.config.with_value(
        "iterate.check.judge_startups_apart", True))
    apart = gate.run_checks(apart_setup, controller, fitted.params)
    assert pooled.startup_quality is None and apart.plant_samples == pooled.plant_samples
    np.testing.assert_allclose((2 * apart.quality + apart.startup_quality) / 3,
                               pooled.quality, rtol=1e-12)
    assert apart.quality != apart.startup_quality


@pytest.mark.parametrize("new, kept, holds", [
    ((0.09, None), (0.09, None), True),     # pooled: a tie keeps
    ((0.08, None), (0.09, None), False),
    ((0.10, 0.07), (0.09, 0.08), False),    # better in the regime, worse from a start-up
    ((0.08, 0.10), (0.09, 0.08), False),    # better from a start-up, worse in the regime
    ((0.09, 0.08), (0.09, 0.08), True),
    ((0.10, float("nan")), (0.09, 0.08), False),
    ((float("nan"), 0.09), (0.09, 0.08), False),
])
def test_a_refit_holds_only_when_no_judged_mean_is_lower(new, kept, holds):
    new_run, kept_run = (gate.CheckRun(q, 100, None, s) for q, s in (new, kept))
    assert new_run.holds_against(kept_run) is holds


@pytest.mark.slow  # three rounds end to end (12 s): the rule itself is tested just below
def test_a_round_judged_apart_is_kept_only_when_neither_mean_falls(monkeypatch):
    check = dict(CHECK, startup_states=1, startup_lo=[0.0, 0.0, 0.05],
                 startup_hi=[0.1, 0.1, 0.4], judge_startups_apart=True)
    table = dict(TINY, iterate={"rounds": 3, "n_states": 1, "t_final": 1.0, "check": check})
    setup, data, fitted = fitted_tiny(table)
    # (whole box, start-ups): the start; a gain in the regime at a start-up's cost (dropped);
    # a gain in both (kept); a start-up's gain at the regime's cost (dropped).
    verdicts = iter([(0.5, 0.3), (0.6, 0.2), (0.6, 0.4), (0.55, 0.5)])

    def check(*args, **kwargs):
        whole_box, startups = next(verdicts)
        return gate.CheckRun(whole_box, 150, None, startups)

    monkeypatch.setattr(iterate, "run_checks", check)
    new_data, _ = iterate_learning(setup, data, fitted, progress=False)
    rounds = new_data.rounds
    assert [r.kept for r in rounds] == [False, True, False]
    assert [(r.check_before, r.check_startup_before) for r in rounds] == [
        (0.5, 0.3), (0.5, 0.3), (0.6, 0.4)]
    assert [(r.check_after, r.check_startup_after) for r in rounds] == [
        (0.6, 0.2), (0.6, 0.4), (0.55, 0.5)]
    assert "check_startup_before" in rounds[0].to_json()


def test_start_ups_judged_apart_need_start_ups_and_a_flag():
    with pytest.raises(ValueError, match="judge_startups_apart = true needs start-up check "
                                         "runs .*startup_states = 0"):
        config_from_dict(dict(TINY, iterate={"rounds": 1, "check": {
            "judge_startups_apart": True}}))
    with pytest.raises(ValueError, match="judge_startups_apart must be true or false"):
        config_from_dict(dict(TINY, iterate={"rounds": 1, "check": {
            "judge_startups_apart": 1}}))


def test_candidates_need_a_seeded_surrogate(monkeypatch):
    import dataclasses

    from jaxmpc.surrogates import SURROGATES, ForestSettings, register_surrogate

    @dataclasses.dataclass(frozen=True)
    class Unseeded:
        spread_weight: float = 0.0

    forest = SURROGATES["forest"]
    monkeypatch.setitem(SURROGATES, "unseeded", dataclasses.replace(
        forest, name="unseeded", settings=Unseeded))
    table = dict(TINY, surrogate={"kind": "unseeded"},
                 iterate={"check": {"candidates": 2}})
    with pytest.raises(ValueError, match="iterate.check.candidates = 2 varies the fit.s seed"):
        prepare(config_from_dict(table))
    assert ForestSettings and register_surrogate  # the registry is the route for a user's kind


def test_format_1_records_upgrade_to_the_check_table_and_the_shuffled_split():
    recorded = {"iterate": {"rounds": 2, "keep_if_not_worse": True, "check_states": 6,
                            "check_t_final": 20.0, "learn_from_checks": True},
                "study": {"variants": {"a": {"iterate.keep_if_not_worse": True,
                                             "iterate.check_states": 5,
                                             "iterate.candidates": 3}}}}
    upgraded = upgrade_config(recorded)
    assert upgraded["iterate"] == {"rounds": 2, "check": {"n_states": 6, "t_final": 20.0,
                                                          "learn_from_checks": True}}
    assert upgraded["learning"] == {"split": "shuffled_windows"}
    assert upgraded["study"]["variants"]["a"] == {"iterate.check.n_states": 5,
                                                  "iterate.check.candidates": 3}
    # keep_if_not_worse = false: the check keys did nothing, and go.
    off = upgrade_config({"iterate": {"keep_if_not_worse": False, "check_states": 9}})
    assert off["iterate"] == {}
    assert recorded["iterate"]["keep_if_not_worse"]  # the record itself is not changed


def test_round_records_read_the_names_of_earlier_versions():
    old = {"round": 1, "kept": False, "held_out_before": 0.09, "held_out_after": 0.05,
           "plant_samples": 300, "candidates": [{"seed": 0, "held_out": 0.1}]}
    record = RoundRecord.from_json(old)
    assert (record.check_before, record.check_after) == (0.09, 0.05)
    assert record.candidates == ({"seed": 0, "check": 0.1},)
    assert RoundRecord.from_json(record.to_json()) == record


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_guarded_iterative_learning_keeps_only_rounds_that_do_not_hurt_the_check_runs():
    table = dict(TINY, iterate={"rounds": 2, "n_states": 3, "t_final": 1.0, "check": CHECK})
    setup, data, fitted = fitted_tiny(table)
    controller = build_controller(setup, fitted)
    start = gate.run_checks(setup, controller, fitted.params).quality
    new_data, new_fit = iterate_learning(setup, data, fitted, progress=False)
    rounds = new_data.rounds
    assert rounds[0].check_before == start
    quality = start
    for r in rounds:
        assert r.check_before == quality
        assert r.kept == (r.check_after >= r.check_before)
        quality = r.check_after if r.kept else quality
    kept = sum(r.windows_added for r in rounds if r.kept)
    assert new_data.learning_set.labels.size == data.learning_set.labels.size + kept
    if not any(r.kept for r in rounds):
        assert new_fit is fitted
    # The check quality of the returned fit is the last kept one.
    assert gate.run_checks(setup, controller, new_fit.params).quality == quality
    # Collection and check runs are plant samples: 3 x 50 per round, 2 x 75 per check
    # (the first check, before round 1, is counted in round 1).
    assert [r.plant_samples for r in rounds] == [150 + 150 + 150, 150 + 150]
    assert new_data.info()["plant_samples"] == 2500 + 450 + 300


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
@pytest.mark.parametrize("pool", [True, False])
def test_a_dropped_rounds_windows_feed_later_refits_only_when_pooled(pool, monkeypatch):
    table = dict(TINY, iterate={"rounds": 2, "n_states": 3, "t_final": 1.0,
                                "check": dict(CHECK, pool_dropped_windows=pool)})
    setup, data, fitted = fitted_tiny(table)
    # The check, scripted: the start, round 1 (worse: dropped), round 2 (kept).
    scripted(monkeypatch, [0.5, 0.4, 0.6])
    sets, _, _ = recording_fit(monkeypatch)
    new_data, new_fit = iterate_learning(setup, data, fitted, progress=False)
    first, second = new_data.rounds
    assert (first.kept, second.kept) == (False, True)
    n_open_loop, added = data.learning_set.labels.size, first.windows_added
    carried = added if pool else 0  # the dropped round's windows
    fitted_on = [s.labels.size for s in sets]
    assert fitted_on == [n_open_loop + added, n_open_loop + carried + second.windows_added]
    assert [r.windows_pooled for r in new_data.rounds] == [n_open_loop + carried, fitted_on[1]]
    # The returned learning set is the one the kept fit learned from.
    assert new_data.learning_set.labels.size == fitted_on[1]


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_rounds_learn_from_every_fits_check_runs(monkeypatch):
    # No collection loops: each round learns from the check runs alone.
    table = dict(TINY, iterate={"rounds": 3, "n_states": 0,
                                "check": dict(CHECK, learn_from_checks=True)})
    setup, data, fitted = fitted_tiny(table)
    first_check = gate.run_checks(setup, build_controller(setup, fitted), fitted.params,
                                  keep_windows=True)
    # The real check runs, their verdicts scripted: the start, round 1 (kept), round 2
    # (dropped), round 3 (kept).
    checked = scripted(monkeypatch, [0.5, 0.6, 0.4, 0.7], real=True)
    fitted_on, _, _ = recording_fit(monkeypatch)
    new_data, new_fit = iterate_learning(setup, data, fitted, progress=False)
    assert [r.kept for r in new_data.rounds] == [True, False, True]
    # Trained on: the records say so.
    assert not any(r.check_states_held_out for r in new_data.rounds)
    n_open_loop = data.learning_set.labels.size
    # Round 1 learns from the first fit's check runs (the same windows as run here), round 2
    # from round 1's, round 3 from round 1's and the dropped round 2's: a dropped fit goes,
    # its check runs stay.
    c0, c1, c2, _ = (c.windows.labels.size for c in checked)
    assert c0 == first_check.windows.labels.size > 0
    np.testing.assert_array_equal(fitted_on[0].features[n_open_loop:],
                                  first_check.windows.features)
    assert [r.check_windows_added for r in new_data.rounds] == [c0, c1, c1 + c2]
    assert [r.windows_added for r in new_data.rounds] == [c0, c1, c1 + c2]
    assert [f.labels.size for f in fitted_on] == [n_open_loop + c0, n_open_loop + c0 + c1,
                                                  n_open_loop + c0 + c1 + c2]
    np.testing.assert_array_equal(fitted_on[2].features[-c2:], checked[2].windows.features)
    assert new_data.learning_set is fitted_on[2] and new_fit.params is not fitted.params
    # Only check runs used the plant: 2 states x 75 samples each time, the first check
    # counted in round 1.
    assert [r.plant_samples for r in new_data.rounds] == [150 + 150, 150, 150]
    assert new_data.rounds[0].collection_mean_y is None


def test_a_nan_check_fails_loudly_at_the_start_and_drops_a_refit_later(monkeypatch):
    table = dict(TINY, iterate={"rounds": 2, "n_states": 1, "t_final": 1.0, "check": CHECK})
    setup, data, fitted = fitted_tiny(table)
    scripted(monkeypatch, [math.nan])
    with pytest.raises(RuntimeError, match="iterate.check: the check runs of the first fit "
                                           "gave a NaN quality"):
        iterate_learning(setup, data, fitted, progress=False)
    # A refit whose check runs fail is dropped and recorded as failed; the next is judged
    # against the kept fit's quality, not against NaN.
    scripted(monkeypatch, [0.5, math.nan, 0.6])
    new_data, _ = iterate_learning(setup, data, fitted, progress=False)
    first, second = new_data.rounds
    assert (first.kept, first.check_failed) == (False, True)
    assert (second.kept, second.check_before, second.check_failed) == (True, 0.5, False)


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_warm_started_rounds_continue_from_the_kept_fit(monkeypatch):
    table = dict(TINY_MLP, iterate={"rounds": 3, "n_states": 2, "t_final": 1.0,
                                    "warm_start": True, "check": CHECK})
    setup, data, fitted = fitted_tiny(table)
    # The check, scripted: the start, round 1 (kept), round 2 (dropped), round 3.
    scripted(monkeypatch, [0.5, 0.6, 0.4, 0.7])
    _, inits, refits = recording_fit(monkeypatch)
    new_data, new_fit = iterate_learning(setup, data, fitted, progress=False)
    assert [r.kept for r in new_data.rounds] == [True, False, True]
    # Round 1 continues from the first fit; rounds 2 and 3 from round 1's (round 2 dropped).
    assert inits[0] is fitted.params
    assert inits[1] is refits[0].params and inits[2] is refits[0].params
    assert new_fit is refits[2]
    # A continued fit keeps the standardisation its weights were trained in.
    np.testing.assert_array_equal(new_fit.params.x_mean, fitted.params.x_mean)
    assert float(new_fit.params.y_std) == float(fitted.params.y_std)


def test_warm_start_needs_a_surrogate_that_can_be_refitted():
    iterate_table = {"rounds": 1, "warm_start": True}
    with pytest.raises(ValueError, match="iterate.warm_start .* 'forest' has no refit"):
        prepare(config_from_dict(dict(TINY, iterate=iterate_table)))
    prepare(config_from_dict(dict(TINY_MLP, iterate=iterate_table)))
    with pytest.raises(ValueError, match="warm_start must be true or false"):
        config_from_dict(dict(TINY_MLP, iterate={"rounds": 1, "warm_start": 1}))


def test_a_closed_loop_of_the_same_shapes_compiles_once_and_gives_the_fresh_numbers():
    # The check runs of iterative learning: the same controller on refitted parameters.
    from jaxmpc.scenario_runs import clear_compiled_loops, compiled_loops

    # An MLP: a refit changes its numbers, not its shapes (a forest's trees change shape).
    setup, data, first = fitted_tiny(TINY_MLP)
    other = fit_surrogate(data.learning_set, setup._replace(
        config=setup.config.with_value("surrogate.mlp.seed", 5)), data.split)
    controller = build_controller(setup, first)
    clear_compiled_loops()
    run_closed_loop(setup, controller, first.params)
    cached, _, _ = run_closed_loop(setup, controller, other.params)
    assert compiled_loops() == 1  # the second run took the first one's executable
    clear_compiled_loops()
    fresh, _, _ = run_closed_loop(setup, controller, other.params)
    for name in ("u", "y", "predicted_cost"):
        np.testing.assert_array_equal(getattr(cached, name), getattr(fresh, name))


#: A tiny chemostat, whose references measure the productivity ``D X`` (``-cost``): the tiny
#: family study's plant, data and forest, with rounds that learn from their check runs.
TINY_CHEMOSTAT = {
    **{k: TINY_FAMILY_STUDY[k] for k in ("plant", "cost", "excitation", "surrogate")},
    "name": "tiny_chemostat",
    "features": {"horizon": 12},
    "controller": {"profile": {"knots": [0, 11]}, "search": {"n_iterations": 5}},
    "closed_loop": {"t_final": 2.0},
    "iterate": {"rounds": 1, "n_states": 0,
                "check": {"n_states": 2, "t_final": 3.0, "learn_from_checks": True}},
}


def test_the_check_runs_score_what_the_plants_references_measure():
    """The chemostat's check runs are judged by their productivity over the long-run window
    (its references' ``value``), not by the biomass (output 0), which a dilution rate too low
    to produce anything maximises."""
    from jaxmpc.diagnostics import window_means
    from jaxmpc.scenario_runs import run_closed_loop as run_scenarios, window_values

    setup, _, fitted = fitted_tiny(TINY_CHEMOSTAT)
    assert setup.spec.reference_metric == "value"
    controller = build_controller(setup, fitted)
    check = gate.run_checks(setup, controller, fitted.params)
    scenarios = setup.config.iterate.check_scenarios()
    result, _, _ = run_scenarios(setup, controller, fitted.params, scenario_config=scenarios)
    window = [(1.0, 3.0)]  # the last two thirds of t_final
    productivity = np.mean([row["value_1_3"] for row in window_values(result, setup, window)])
    biomass = np.mean([row["mean_y_1_3"] for row in window_means(result.y, 0.1, window)])
    assert check.quality == pytest.approx(productivity, rel=1e-6)
    assert abs(productivity - biomass) > 0.1 * abs(biomass)
    # The CSTR's references measure the mean output: its checks score output 0 (the shipped
    # figures unchanged), as test_guarded_iterative_learning_... checks end to end.
    assert prepare(config_from_dict(TINY)).spec.reference_metric == "mean_y"
