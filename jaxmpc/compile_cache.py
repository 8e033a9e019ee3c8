"""A persistent XLA compilation cache, on by default for runs of a config.

A data seed of a setting compiles a few hundred programs (the excitation, the features, each
fit, the check runs and the closed loop); a second run of the same setting, or of a study's
next seed, compiles the same programs again. JAX can keep compiled programs on disk
(``jax_compilation_cache_dir``): [`use_compilation_cache`][jaxmpc.compile_cache.use_compilation_cache], called by
`jaxmpc.pipeline.prepare`, points it at the user's cache folder,
``$XDG_CACHE_HOME/jaxmpc/xla`` (``~/.cache/jaxmpc/xla``).

JAX keys each entry by the program itself (its HLO), the compile options, the backend and
the versions of jax and jaxlib, so a changed program or another version never reuses a stale
entry, and a cached program computes exactly what a fresh compilation would.

* ``JAXMPC_COMPILATION_CACHE=off`` (or ``0``) switches it off; a folder path moves it.
* A cache folder the user set for JAX (``JAX_COMPILATION_CACHE_DIR``, or
  ``jax.config.update("jax_compilation_cache_dir", ...)``) is left as it is.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ENVIRONMENT", "cache_folder", "use_compilation_cache"]

#: The environment variable that moves the cache (a folder) or switches it off (``off``).
ENVIRONMENT = "JAXMPC_COMPILATION_CACHE"

#: Programs that compile faster than this are not written (the small ones: reading them back
#: would cost about as much).
MIN_COMPILE_S = 0.2


def cache_folder() -> Path | None:
    """Where the cache lives: `ENVIRONMENT`'s folder, else the user's cache folder;
    ``None`` when it is switched off."""
    setting = os.environ.get(ENVIRONMENT, "").strip()
    if setting.lower() in ("off", "0", "false", "no"):
        return None
    if setting:
        return Path(setting).expanduser()
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "jaxmpc" / "xla"


def use_compilation_cache() -> Path | None:
    """Turn on JAX's persistent compilation cache in [`cache_folder`][jaxmpc.compile_cache.cache_folder] (once per
    process; a folder already set for JAX wins). Returns the folder in use, ``None`` when
    the cache is off or its folder cannot be made (the run then compiles as without it)."""
    import jax

    current = jax.config.jax_compilation_cache_dir
    if current:
        return Path(current)
    folder = cache_folder()
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    return folder
