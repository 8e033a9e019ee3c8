"""Plants and costs by reference: a built-in name or a user factory ``"module:function"``.

``[plant]`` and ``[cost]`` in a config are [`PlantRef`][jaxmpc.registry.PlantRef] and [`CostRef`][jaxmpc.registry.CostRef]: either the
``name`` of a built-in (`jaxmpc.plants.BUILTIN_PLANTS`,
`jaxmpc.costs.BUILTIN_COSTS`) or a ``factory``, ``"package.module:function"`` or
``"path/to/file.py:function"`` (a relative path is taken from the config file's folder),
called with the keyword arguments of ``options``. A plant factory returns a
[`Plant`][jaxmpc.plant.Plant] or a [`PlantSpec`][jaxmpc.plant.PlantSpec]; a cost factory returns a
cost ``cost(y_future: (N, n_y), u_future: (N, n_u)) -> scalar``.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import inspect
import sys
from pathlib import Path
from typing import Callable

from jaxmpc._checks import (
    INFINITE_OK,
    NON_NEGATIVE,
    Constraint,
    check_settings,
    described,
    setting,
)
from jaxmpc.costs import BUILTIN_COSTS, Cost, check_cost, with_output_bounds
from jaxmpc.plant import PlantSpec
from jaxmpc.plants import BUILTIN_PLANTS, PLANT_FAMILIES


def resolve_factory(name: str, where: str, base_dir: str | Path | None = None) -> Callable:
    """The callable ``name`` names (``"package.module:function"`` or
    ``"path/to/file.py:function"``); ``ValueError`` naming ``where`` if it cannot be found."""
    if not isinstance(name, str) or name.count(":") != 1:
        raise ValueError(f"{where} must be 'package.module:function' or "
                         f"'path/to/file.py:function'; got {name!r}")
    module_name, _, attribute = name.partition(":")
    if not module_name or not attribute.isidentifier():
        raise ValueError(f"{where} must be 'package.module:function' or "
                         f"'path/to/file.py:function'; got {name!r}")
    if module_name.endswith(".py"):
        path = Path(module_name)
        if not path.is_absolute():
            path = Path(base_dir or ".") / path
        if not path.is_file():
            raise ValueError(f"{where}: file not found: {str(path)!r} (from {name!r})")
        unique = f"_jaxmpc_user_{abs(hash(str(path.resolve())))}"
        spec = importlib.util.spec_from_file_location(unique, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[unique] = module  # dataclasses and pickling look the module up
        try:
            spec.loader.exec_module(module)
        except (Exception, SystemExit) as err:  # a user's file: any failure, an exit too
            raise ValueError(f"{where} {name!r}: importing {str(path)!r} failed: "
                             f"{err!r}") from err
    else:
        try:
            module = importlib.import_module(module_name)
        except (Exception, SystemExit) as err:
            raise ValueError(f"{where} {name!r}: cannot import module {module_name!r} "
                             f"({err!r})") from err
    function = getattr(module, attribute, None)
    if not callable(function):
        raise ValueError(f"{where}: {module_name!r} has no function {attribute!r}")
    return function


def _call(factory: Callable, options: dict, where: str, reference: str):
    """``factory(**options)``; any exception it raises (or a ``SystemExit``) becomes one
    ``ValueError`` naming ``reference``, the factory string or built-in name."""
    try:
        inspect.signature(factory).bind(**options)
    except TypeError as err:
        raise ValueError(f"{where}.options {options!r} do not fit the factory "
                         f"{getattr(factory, '__name__', factory)!r}: {err}") from err
    except ValueError:  # no signature (a builtin): let the call tell
        pass
    try:
        return factory(**options)
    except ValueError:
        raise
    except (Exception, SystemExit) as err:  # a user's factory: any failure, named
        raise ValueError(f"{where} factory {reference!r} raised {err!r}") from err


def _pick(name: str, factory: str, builtins: dict, where: str, base_dir) -> Callable:
    if bool(name) == bool(factory):
        raise ValueError(f"[{where}] needs exactly one of name (a built-in: "
                         f"{sorted(builtins)}) or factory ('module:function'); got "
                         f"name={name!r}, factory={factory!r}")
    if name:
        if name not in builtins:
            raise ValueError(f"{where}.name must be one of {sorted(builtins)}; got {name!r}")
        return builtins[name]
    return resolve_factory(factory, f"{where}.factory", base_dir)


@dataclasses.dataclass(frozen=True)
class PlantRef:
    """``[plant]``: the plant, a built-in ``name`` or a user ``factory``, and its options.

    Attributes:
        name: a registered plant (``cstr``, ``chemostat``; `PLANTS`).
        factory: ``"file.py:function"`` (relative to the config's folder) or
            ``"module:function"`` returning a [`PlantSpec`][jaxmpc.plant.PlantSpec]. A factory
            string runs that code, as an import does: load configs you trust.
        options: keyword arguments of the factory (``integrator``, plant parameters).
    """

    # Checked when the plant is built (an unset reference means "the config's plant").
    name: str = setting("", Constraint("exactly one of ``name`` and ``factory``"))
    factory: str = ""
    options: dict = dataclasses.field(default_factory=dict)

    def build(self, base_dir: str | Path | None = None) -> PlantSpec:
        """Call the factory: a [`PlantSpec`][jaxmpc.plant.PlantSpec] (a bare plant gets no
        defaults); ``ValueError`` naming ``plant.*`` for a bad reference, bad options or a
        factory that returns something else."""
        factory = _pick(self.name, self.factory, BUILTIN_PLANTS, "plant", base_dir)
        where = f"plant {self.name or self.factory!r}"
        try:
            made = _call(factory, self.options, "plant", self.name or self.factory)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from err
        return PlantSpec.of(made, f"plant.factory {self.factory!r}" if self.factory
                            else where)


def _output_bounds(hi, name, settings) -> None:
    """The soft output bounds together (both fields: checked once, with ``output_hi``)."""
    lo = settings.output_lo
    if any(v == float("inf") for v in lo) or any(v == -float("inf") for v in hi):
        raise ValueError(f"output_lo may not be +inf nor output_hi -inf (an infinite "
                         f"bound is no bound on its side); got output_lo={list(lo)!r}, "
                         f"output_hi={list(hi)!r}")
    if lo and hi and (len(lo) != len(hi) or any(a > b for a, b in zip(lo, hi))):
        raise ValueError(f"output_lo and output_hi must have one value per output with "
                         f"lo <= hi; got {list(lo)!r}, {list(hi)!r}")


@dataclasses.dataclass(frozen=True)
class CostRef:
    """``[cost]``: the economic cost, a built-in ``name`` or a user ``factory``, and its
    options; ``output_lo`` / ``output_hi`` add the soft output bounds of
    [`with_output_bounds`][jaxmpc.costs.with_output_bounds].

    Attributes:
        name: a registered cost: ``economic`` (the default; options ``alpha``,
            ``output_index``) or ``tracking`` (``reference``, ``input_weight``,
            ``input_reference``).
        factory: ``"file.py:function"`` or ``"module:function"`` returning a cost
            ``cost(y_future: (N, n_y), u_future: (N, n_u)) -> scalar`` (lower is better).
            It runs that code, as an import does.
        options: keyword arguments of the cost's factory.
        output_lo: soft lower bound per output (empty: none; ``-inf``: none on that
            output).
        output_hi: soft upper bound per output (empty: none; ``inf``: none on that output).
        bound_weight: weight of the squared bound violation added to the cost.
    """

    # Checked when the cost is built (no name and no factory: the economic cost).
    name: str = setting("", Constraint("at most one of ``name`` and ``factory``"))
    factory: str = ""
    options: dict = dataclasses.field(default_factory=dict)
    output_lo: tuple[float, ...] = setting((), Constraint(
        "one value per output, with ``output_hi``; not ``+inf``"), metadata=INFINITE_OK)
    output_hi: tuple[float, ...] = setting((), described(
        "``>= output_lo``; not ``-inf``", _output_bounds), metadata=INFINITE_OK)
    bound_weight: float = setting(100.0, NON_NEGATIVE)

    def __post_init__(self):
        check_settings(self)

    def build(self, horizon: int, n_y: int, n_u: int,
              base_dir: str | Path | None = None) -> Cost:
        """The cost, checked on ``((N, n_y), (N, n_u))`` inputs before any data exist;
        ``ValueError`` naming ``cost.*`` otherwise."""
        name = self.name or ("" if self.factory else "economic")
        factory = _pick(name, self.factory, BUILTIN_COSTS, "cost", base_dir)
        where = f"cost {name or self.factory!r}"
        try:
            cost = _call(factory, self.options, "cost", name or self.factory)
            if not callable(cost):
                raise ValueError(f"the factory must return a cost function "
                                 f"cost(y_future, u_future); got {cost!r}")
            if self.output_lo or self.output_hi:
                cost = with_output_bounds(cost, self.output_lo or None, self.output_hi or None,
                                          self.bound_weight)
            check_cost(cost, horizon, n_y, n_u)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from err
        return cost
