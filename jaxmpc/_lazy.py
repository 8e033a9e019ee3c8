"""The numerical libraries, imported at their first use.

The modules that declare a config's settings (the features, the excitation, the controller,
the surrogates, the plants, ...) also hold the JAX code that uses them. They import JAX,
flax, optax and diffrax from here, so that reading a config, and refusing a bad one, imports
none of them: ``jaxmpc run`` with a misspelt ``--set`` key answers before JAX loads (issue
41). The first attribute read of ``jnp`` (``jnp.zeros``, in a function body) imports
``jax.numpy``; from then on the stand-in holds the module's names, so that reads are plain
attribute reads.

What must not read a stand-in at import time: a decorator (``@jax.jit`` is
``jaxmpc._lazy.jit``), a default argument, a base class or a module-level alias. Those
would import the library with the module; ``tests/test_fast_cli.py`` checks, in a fresh
process, that a config is read and refused with none of them in ``sys.modules``.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import types


class LazyModule(types.ModuleType):
    """A stand-in for the module ``name``, imported at the first read of one of its names.

    Unlike ``importlib.util.LazyLoader`` it puts nothing in ``sys.modules`` until the real
    import, and it can stand for a submodule (``jax.numpy``) without importing its parent.
    """

    def __getattr__(self, attr: str):
        module = importlib.import_module(self.__name__)
        # The module's names, copied once: later reads find them without this method. A name
        # the module gains later (a submodule imported afterwards) still comes through here.
        self.__dict__.update(module.__dict__)
        return getattr(module, attr)

    def __repr__(self) -> str:
        return f"<lazy module {self.__name__!r}>"


jax = LazyModule("jax")
jnp = LazyModule("jax.numpy")
optax = LazyModule("optax")
diffrax = LazyModule("diffrax")


class _LazyJit:
    """``jax.jit(fun, **jit_kwargs)``, built at the first call rather than at import: one
    jitted function for the process, as ``@jax.jit`` on a module-level function is. Its
    other attributes (``lower``, ``_cache_size``, ``clear_cache``) are the jitted
    function's."""

    def __init__(self, fun, jit_kwargs):
        functools.update_wrapper(self, fun)
        self._fun, self._jit_kwargs, self._jitted = fun, jit_kwargs, None

    def _get(self):
        if self._jitted is None:
            self._jitted = jax.jit(self._fun, **self._jit_kwargs)
        return self._jitted

    def __call__(self, *args, **kwargs):
        return self._get()(*args, **kwargs)

    def __getattr__(self, name: str):
        return getattr(self._get(), name)


def jit(fun=None, **jit_kwargs):
    """``@jit(static_argnums=...)``: ``jax.jit`` for a module-level function, built at its
    first call."""
    if fun is None:
        return functools.partial(jit, **jit_kwargs)
    return _LazyJit(fun, jit_kwargs)


def static_field(**kwargs):
    """A field of a [`pytree_dataclass`][jaxmpc._lazy.pytree_dataclass] that is not a leaf
    but part of the tree's structure (a depth, the layer widths): jit treats it as static."""
    return dataclasses.field(metadata={"static": True}, **kwargs)


def pytree_dataclass(cls):
    """A frozen dataclass that JAX flattens into its fields (``flax.struct.dataclass``
    without flax at import): the fields made with [`static_field`][jaxmpc._lazy.static_field]
    are static, the others leaves; ``replace(**changes)`` gives a copy.

    It is registered with JAX when its first instance is made, or unpickled (a process that
    receives one need not have made one): a tree reaches JAX only once one exists, and
    ``import`` of the module that declares it needs no JAX."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    fields = dataclasses.fields(cls)
    data = [f.name for f in fields if not f.metadata.get("static")]
    meta = [f.name for f in fields if f.metadata.get("static")]
    dataclass_init = cls.__init__
    registered = False

    def register() -> None:
        nonlocal registered
        if not registered:
            jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)
            registered = True

    def __init__(self, *args, **kwargs):
        register()
        dataclass_init(self, *args, **kwargs)

    def __setstate__(self, state: dict) -> None:  # pickle and copy bypass __init__
        register()
        self.__dict__.update(state)

    functools.update_wrapper(__init__, dataclass_init)
    cls.__init__ = __init__
    cls.__setstate__ = __setstate__
    cls.replace = lambda self, **changes: dataclasses.replace(self, **changes)
    return cls
