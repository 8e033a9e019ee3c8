"""Validation at the Python boundary: every error names the argument and shows the value."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

#: Field metadata of a float setting for which ``inf`` means "off" (a threshold): the config
#: builder ([`jaxmpc.table_builder.coerce_value`][jaxmpc.table_builder.coerce_value]) refuses NaN in every float setting, and inf
#: in every one without this.
INFINITE_OK = {"infinite_ok": True}

#: Caps on sizes a user sets, so that a typo is a clear error naming the field and the cap,
#: not a memory kill or a run that never returns.
MAX_SCENARIOS = 100_000  # closed loops of one batch: initial states x seeds
MAX_RUN_SAMPLES = 1_000_000  # samples of one closed loop (t_final / tau), or of a horizon
MAX_BLOCKS = 1_000  # time blocks of a split
MAX_CPU_DEVICES = 256  # JAX CPU devices of one process


def capped_int(value, name: str, cap: int, minimum: int = 0) -> int:
    """An integer in ``[minimum, cap]``; ``ValueError`` naming ``name`` and the cap."""
    value = positive_int(value, name, minimum)
    if value > cap:
        raise ValueError(f"{name} = {value:,} is more than the cap of {cap:,}")
    return value


def as_box(lo, hi, name: str = "input box") -> tuple[np.ndarray, np.ndarray]:
    """Return ``(lo, hi)`` as float arrays of shape ``(n,)``; raise on an empty or reversed box."""
    lo_arr = np.atleast_1d(np.asarray(lo, dtype=float))
    hi_arr = np.atleast_1d(np.asarray(hi, dtype=float))
    if lo_arr.ndim != 1 or lo_arr.shape != hi_arr.shape or lo_arr.size == 0:
        raise ValueError(
            f"{name}: lo and hi must be 1-D of equal, non-zero length; got lo={lo!r}, hi={hi!r}"
        )
    if not (np.all(np.isfinite(lo_arr)) and np.all(np.isfinite(hi_arr))):
        raise ValueError(f"{name}: bounds must be finite; got lo={lo!r}, hi={hi!r}")
    if np.any(lo_arr >= hi_arr):
        raise ValueError(f"{name}: need lo < hi in every channel; got lo={lo!r}, hi={hi!r}")
    return lo_arr, hi_arr


def positive_int(value, name: str, minimum: int = 1) -> int:
    """An integer ``>= minimum`` (bools rejected)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def finite_array(value, name: str, ndim: int | None = None) -> np.ndarray:
    """A finite float array, optionally of a given rank."""
    arr = np.asarray(value, dtype=float)
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[:5].tolist()
        raise ValueError(f"{name} contains NaN or inf (first positions {bad})")
    return arr


def as_signal(value, name: str) -> np.ndarray:
    """A recorded signal as ``(T, n)``: a 1-D array is one channel."""
    arr = finite_array(value, name)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (T,) or (T, n); got shape {arr.shape}")
    return arr


def _finite_number(value, name: str, positive: bool) -> float:
    """``value`` as a float; ``ValueError`` unless it is a finite number ``> 0``
    (``positive``) or ``>= 0`` (bools rejected)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
            or not (np.isfinite(value) and (value > 0 if positive else value >= 0)):
        raise ValueError(f"{name} must be finite and {'>' if positive else '>='} 0; "
                         f"got {value!r}")
    return float(value)


def non_negative_number(value, name: str) -> float:
    """``value`` as a float; ``ValueError`` unless it is a finite number ``>= 0``."""
    return _finite_number(value, name, positive=False)


def positive_number(value, name: str) -> float:
    """``value`` as a float; ``ValueError`` unless it is a finite number ``> 0``."""
    return _finite_number(value, name, positive=True)


def check_spread_weight(spread_weight) -> float:
    """``spread_weight`` (the weight of the ensemble spread added to a surrogate's mean) as a
    float; ``ValueError`` unless it is a finite number ``>= 0``."""
    return non_negative_number(spread_weight, "spread_weight")


def finite_positive(value, name: str) -> float:
    """A finite number ``> 0`` (a duration: ``t_final``); ``ValueError`` naming ``name``."""
    return _finite_number(value, name, positive=True)


def finite_box(values, name: str) -> None:
    """``ValueError`` naming ``name`` unless every value of a box corner is finite."""
    if not np.all(np.isfinite(np.asarray(values, dtype=float))):
        raise ValueError(f"{name} must be finite; got {list(values)!r}")


def path_name(name: str, what: str = "name") -> str:
    """A name that is also a folder name: no path separator, not empty, not starting with a
    dot (no ``..``, no hidden folders), so that outputs named by it stay inside the output folder."""
    if not isinstance(name, str) or not name or name.startswith(".") or "/" in name \
            or "\\" in name or "\0" in name:
        raise ValueError(f"{what} must be a plain folder name (no '/', no leading '.'); "
                         f"got {name!r}")
    return name


# ---------------------------------------------------------------------------------------------
# Constraints of settings, declared once in field metadata: the config reference shows their
# text, and check_settings (from the dataclass's __post_init__) checks them.

@dataclasses.dataclass(frozen=True)
class Constraint:
    """A setting's constraint: ``text`` as the config reference shows it, and ``check(value,
    name, settings)``, which raises a ``ValueError`` naming the field (``settings``: the
    dataclass, for a constraint relative to another field). ``check = None``: the setting is
    checked where it is used, and ``text`` says it (a plant reference, when it is built)."""

    text: str
    check: Callable[[Any, str, Any], None] | None = None  # None: checked where it is used


def setting(default: Any, constraint: Constraint, metadata: dict | None = None):
    """A dataclass field with ``default`` and ``constraint`` in its metadata."""
    return dataclasses.field(default=default,
                             metadata={**(metadata or {}), "constraint": constraint})


def constraint_of(field: dataclasses.Field) -> Constraint | None:
    """The constraint a field declares, if any."""
    return field.metadata.get("constraint")


def check_settings(settings) -> None:
    """Check every constrained field of the dataclass instance ``settings``, in field order
    (the first failure is the error)."""
    for field in dataclasses.fields(settings):
        declared = constraint_of(field)
        if declared is not None and declared.check is not None:
            declared.check(getattr(settings, field.name), field.name, settings)


def at_least(minimum: int, cap: int | None = None) -> Constraint:
    """An integer ``>= minimum`` (and ``<= cap``, a size cap, when given)."""
    def check(value, name, _):
        if cap is None:
            positive_int(value, name, minimum)
        else:
            capped_int(value, name, cap, minimum)
    return Constraint(f">= {minimum}", check)


def at_least_field(other: str) -> Constraint:
    """An integer ``>= minimum`` and ``>=`` the field ``other``."""
    def check(value, name, settings):
        positive_int(value, name)
        if value < getattr(settings, other):
            raise ValueError(f"{name} ({value}) must be >= {other} ({getattr(settings, other)})")
    return Constraint(f">= {other}", check)


def interval(lo: float, hi: float, closed: str = "[]") -> Constraint:
    """A number in the interval from ``lo`` to ``hi``, ``closed`` saying which ends belong
    (``"[]"``, ``"()"``, ``"[)"``, ``"(]"``)."""
    text = f"in {closed[0]}{lo:g}, {hi:g}{closed[1]}"

    def check(value, name, _):
        ok = (isinstance(value, (int, float, np.number)) and not isinstance(value, bool)
              and (lo <= value if closed[0] == "[" else lo < value)
              and (value <= hi if closed[1] == "]" else value < hi))
        if not ok:
            raise ValueError(f"{name} must be {text}; got {value!r}")
    return Constraint(text, check)


def one_of(choices, text: str) -> Constraint:
    """A name among ``choices`` (a mapping or a collection, read at check time)."""
    def check(value, name, _):
        if value not in choices:
            shown = sorted(choices) if isinstance(choices, dict) else list(choices)
            raise ValueError(f"{name} must be one of {shown}; got {value!r}")
    return Constraint(text, check)


def optional(inner: Constraint) -> Constraint:
    """``None``, or a value ``inner`` accepts."""
    def check(value, name, settings):
        if value is not None:
            inner.check(value, name, settings)
    return Constraint(inner.text, check)


def each(inner: Constraint, text: str | None = None) -> Constraint:
    """A list whose every item ``inner`` accepts (named ``name[i]``)."""
    def check(values, name, settings):
        for i, value in enumerate(values):
            inner.check(value, f"{name}[{i}]", settings)
    return Constraint(text or f"each {inner.text}", check)


def described(text: str, check: Callable[[Any, str, Any], None]) -> Constraint:
    """A constraint of its own: ``text`` and a ``check(value, name, settings)``."""
    return Constraint(text, check)


#: A finite number > 0.
POSITIVE = Constraint("> 0", lambda value, name, _: positive_number(value, name))
#: A finite number >= 0.
NON_NEGATIVE = Constraint(">= 0", lambda value, name, _: non_negative_number(value, name))
#: A duration: a finite number > 0.
FINITE_POSITIVE = Constraint("finite, > 0", lambda value, name, _: finite_positive(value, name))
#: A seed or a count that may be zero: an integer >= 0.
SEED = at_least(0)
#: A box corner whose every value is finite (empty: the plant spec's).
FINITE_BOX = Constraint("finite", lambda value, name, _: finite_box(value, name))
