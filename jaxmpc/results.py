"""What a run, a round of iterative learning and a study leave, as typed records.

Each is a frozen dataclass with ``to_json()`` (plain JSON types, what the files hold) and
``from_json(data)`` (which reads every earlier format through [`jaxmpc.migrations`][jaxmpc.migrations]). A
record also reads as a read-only mapping of its JSON keys (``metrics["average"]``), so that
code written against the files reads the record the same way.

* [`RunMetrics`][jaxmpc.results.RunMetrics] - a run's ``metrics.json`` ([`jaxmpc.records.run_metrics`][jaxmpc.records.run_metrics]);
* [`RoundRecord`][jaxmpc.results.RoundRecord] - one round of iterative learning ([`jaxmpc.iterate`][jaxmpc.iterate]);
* [`StudySummary`][jaxmpc.results.StudySummary] - a study's ``study.json`` ([`jaxmpc.study_report.summarise_study`][jaxmpc.study_report.summarise_study]).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from typing import Any

from jaxmpc.migrations import upgrade_round, upgrade_run, upgrade_study

__all__ = ["RoundRecord", "RunMetrics", "StudySummary"]

#: Field metadata of a key a record leaves out of its JSON while unset (``None``).
OPTIONAL = {"optional": True}


def _as_json(value):
    return json.loads(json.dumps(value))


class _Record(Mapping):
    """A typed record: fields by attribute, JSON by `to_json` / `from_json`, and
    a read-only mapping of its JSON keys."""

    def _keys(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self)
                if not (f.metadata.get("optional") and getattr(self, f.name) is None)]

    def __getitem__(self, key: str):
        if key not in self._keys():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())

    def to_json(self) -> dict:
        """The record as the file holds it (plain JSON types)."""
        return _as_json({key: getattr(self, key) for key in self._keys()})

    @classmethod
    def _upgrade(cls, data: dict) -> dict:
        return data

    @classmethod
    def from_json(cls, data: Mapping):
        """The record of ``data`` (today's format or an earlier one); a ``ValueError``
        naming the keys it does not know or misses."""
        data = cls._upgrade(dict(data))
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(fields))
        required = [name for name, f in fields.items() if f.default is dataclasses.MISSING
                    and f.default_factory is dataclasses.MISSING]
        missing = sorted(set(required) - set(data))
        if unknown or missing:
            raise ValueError(f"{cls.__name__}: unknown keys {unknown}, missing keys {missing}")
        return cls(**data)

    def replace(self, **changes):
        """The record with ``changes`` (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


@dataclasses.dataclass(frozen=True, eq=False)
class RoundRecord(_Record):
    """What one round of iterative learning ran, added and decided (``round`` 0: the choice
    among ``[iterate.check] candidates``, each ``{"seed", "check", "test_mae",
    "plant_samples"}``). ``check_before`` / ``check_after``: the check runs' quality of the
    kept fit and of the refit; ``check_failed``: the refit's check runs gave NaN (dropped).
    ``check_states_held_out`` is false where the check runs' windows are trained on.
    ``deployed``: which fit the round deployed (``"scored"`` or ``"all_rows"``), with the
    check runs' quality of each (``check_scored``, ``check_all_rows``). With ``[iterate.check]
    judge_startups_apart``, ``check_startup_before`` / ``check_startup_after``: the start-up
    check runs' quality of the kept fit and of the refit (``check_before`` / ``check_after``
    are then the whole box's)."""

    round: int
    kept: bool
    plant_samples: int
    test_mae: float | None = None
    collection_mean_y: dict | None = None
    windows_added: int = 0
    check_windows_added: int = 0
    windows_pooled: int = 0
    closed_loop_s: float = 0.0
    refit_s: float = 0.0
    check_s: float = 0.0
    check_before: float | None = None
    check_after: float | None = None
    check_failed: bool = False
    check_states_held_out: bool | None = None
    candidates: tuple = ()
    chosen: int | None = None
    deployed: str | None = None
    check_scored: float | None = None
    check_all_rows: float | None = None
    check_startup_before: float | None = dataclasses.field(default=None, metadata=OPTIONAL)
    check_startup_after: float | None = dataclasses.field(default=None, metadata=OPTIONAL)

    def __post_init__(self):
        object.__setattr__(self, "candidates", tuple(dict(c) for c in self.candidates))

    @classmethod
    def _upgrade(cls, data: dict) -> dict:
        return upgrade_round(data)

    def __eq__(self, other):  # equal to its own kind, field by field
        if not isinstance(other, RoundRecord):
            return NotImplemented
        return self.to_json() == other.to_json()

    __hash__ = None


@dataclasses.dataclass(frozen=True, eq=False)
class RunMetrics(_Record):
    """A run's metrics (``metrics.json``): per scenario (``per_state``, a row per initial
    state, with every report window's mean) and over the scenarios (``average``, ``worst``,
    failed ones left out), the fractions of every reference value the plant spec names
    (``fraction_of``), the fit's test scores (``surrogate``), the data's size (``data``),
    the phase timings (``timing``), the config as written and the settings as resolved.
    ``search``: the controller's search in words (``"torczon, 1 start(s) x 30
    iterations"``); ``None`` in runs recorded before it."""

    name: str
    plant: str
    integrator: str
    tau: float
    initial_states: list
    n_scenarios: int
    windows: list
    per_state: list
    failed_scenarios: list
    guarded_steps: int
    trust_shrunk_steps: int
    mean_abs_cost_gap: float | None
    average: dict
    worst: dict
    average_value: dict
    references: dict
    reference_metric: str
    fraction_of: dict
    surrogate: dict
    data: dict
    timing: dict
    config: dict
    code: Any
    settings: dict
    search: str | None = None

    @classmethod
    def _upgrade(cls, data: dict) -> dict:
        return upgrade_run(data)


@dataclasses.dataclass(frozen=True, eq=False, kw_only=True)
class StudySummary(_Record):
    """A study's summary (``study.json``): per variant, per data seed and over the seeds
    (``variants``), on ``n_states`` initial states and the report ``windows`` (the headline is
    the last); the study's settings and config as run, the packages that measured it, and,
    where known, the perfect-model yardstick, the plant family's per-member results and the
    command that ran it."""

    format: int
    command: str | None = dataclasses.field(default=None, metadata=OPTIONAL)
    name: str
    plant: str
    study: dict
    n_states: int
    initial_states: list
    windows: list
    headline: str
    references: dict
    reference: str
    collapse_threshold: float | None
    config: dict
    packages: dict | None = dataclasses.field(default=None, metadata=OPTIONAL)
    variants: dict
    perfect_model: dict | None = dataclasses.field(default=None, metadata=OPTIONAL)
    family: dict | None = dataclasses.field(default=None, metadata=OPTIONAL)

    @classmethod
    def _upgrade(cls, data: dict) -> dict:
        return upgrade_study(data)
