"""The output rule: where a run, a sweep, a study and its variants may write.

Every folder the project writes is checked here, before any work:

* [`folder_name`][jaxmpc.outputs.folder_name] is the one function that makes a name (a variant, a sweep value, a
  family member) into a folder name: it cannot be ``.`` or ``..``, holds no separator, and
  [`folder_names`][jaxmpc.outputs.folder_names] refuses two names that would share a folder, naming both.
* [`check_inside`][jaxmpc.outputs.check_inside] resolves a path and refuses one that leaves its root (a symlink or a
  ``..`` included).
* [`check_output_folder`][jaxmpc.outputs.check_output_folder] refuses an output folder that is a file, holds files (unless
  replacing is asked for), or is or contains the folder of any input the run reads: replacing
  it whole would delete the user's config, plant or recording.
* [`output_lock`][jaxmpc.outputs.output_lock] holds a lock beside an output folder while it is written; a second
  writer is refused with the holder's pid.

The messages name the argument (``out_dir``) and the value; `jaxmpc.cli` speaks of
flags.
"""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path

__all__ = ["folder_name", "folder_names", "check_inside", "check_output_folder",
           "check_output_file",
           "output_lock", "OutputLocked", "process_alive"]

_UNSAFE = re.compile(r"[^A-Za-z0-9_.=-]+")


def folder_name(name: str) -> str:
    """``name`` as a folder name: runs of characters other than letters, digits and
    ``_.=-`` become ``_``, leading dots become ``_`` (no ``.``, ``..`` or hidden folder),
    at most 120 characters, never empty. Two names can give one folder:
    [`folder_names`][jaxmpc.outputs.folder_names] checks a set of them."""
    if not isinstance(name, str):
        raise ValueError(f"a name must be a string; got {name!r}")
    slug = _UNSAFE.sub("_", name).strip("_")
    slug = re.sub(r"^\.+", lambda m: "_" * len(m.group()), slug)[:120]
    return slug or "_"


def folder_names(names, what: str) -> dict[str, str]:
    """``{name: folder_name(name)}`` for every name of ``names``; ``ValueError`` naming
    ``what`` and both names when two of them would share a folder."""
    folders: dict[str, str] = {}
    owner: dict[str, str] = {}
    for name in names:
        folder = folder_name(name)
        if folder in owner:
            raise ValueError(f"{what}: {owner[folder]!r} and {name!r} would both be written "
                             f"to the folder {folder!r}; rename one of them")
        owner[folder] = name
        folders[name] = folder
    return folders


def check_inside(path: str | Path, root: str | Path, what: str) -> Path:
    """``path`` resolved; ``ValueError`` naming ``what`` unless it lies under ``root``
    (resolved too, so a ``..`` or a symlink cannot lead out)."""
    resolved, top = Path(path).resolve(), Path(root).resolve()
    if resolved != top and top not in resolved.parents:
        raise ValueError(f"{what} {str(path)!r} resolves to {str(resolved)!r}, outside "
                         f"{str(top)!r}")
    return resolved


def _input_folders(inputs) -> list[Path]:
    return [Path(p).resolve() for p in inputs]


def check_output_folder(out_dir: str | Path, inputs=(), replace: bool = False,
                        resume: bool = False) -> Path:
    """``out_dir`` checked as an output folder before any work; returns it (as given).

    ``ValueError`` naming ``out_dir`` when it is a file; when it already holds files and
    neither ``replace`` (a run replaces it whole) nor ``resume`` (a study adds to it) is set;
    when it is, or contains, an input file of ``inputs`` or the folder one lies in
    (whatever ``replace`` says: replacing it would delete that input); or when it cannot
    be created or written. Creates nothing."""
    out = Path(out_dir)
    resolved = out.resolve()
    for source in _input_folders(inputs):
        if resolved in source.parents or resolved == source:
            raise ValueError(f"out_dir {str(out)!r} is or contains the folder of the input "
                             f"{str(source)!r}: replacing it would delete that input; "
                             f"choose another output folder")
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir {str(out)!r} is a file, not a folder")
    if out.exists() and not (replace or resume) and any(out.iterdir()):
        raise ValueError(f"out_dir {str(out)!r} already holds files; replace it (force) or "
                         f"choose another output folder")
    # Nothing is created yet (a run refused later leaves no folder): the nearest existing
    # folder above must be one, and writable.
    existing = resolved.parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"out_dir {str(out)!r}: cannot create it, {str(existing)!r} is a "
                         f"file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"out_dir {str(out)!r}: {str(existing)!r} is not writable")
    return out


def check_output_file(path: str | Path, inputs=(), what: str = "output file") -> Path:
    """``path`` checked as a file to be written: ``ValueError`` naming ``what`` when it is a
    folder, or one of ``inputs`` (writing it would replace that input)."""
    resolved = Path(path).resolve()
    if resolved in _input_folders(inputs):
        raise ValueError(f"{what} {str(path)!r} is an input of the run; writing it would "
                         f"replace it")
    if resolved.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a folder, not a file")
    return Path(path)


class OutputLocked(ValueError):
    """Another live process holds the lock of an output folder."""


def _lock_path(out: Path) -> Path:
    resolved = out.resolve()
    return resolved.parent / f".{resolved.name}.lock"


def _holder(lock: Path) -> int | None:
    try:
        return int(lock.read_text().strip() or "0") or None
    except (OSError, ValueError):
        return None


def process_alive(pid: int) -> bool:
    """Whether a process of that pid runs (one of another user's counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def output_lock(out_dir: str | Path):
    """Hold the lock of the output folder ``out_dir`` (a file ``.<name>.lock`` beside it,
    holding this process's pid) while the block runs. ``OutputLocked`` (a ``ValueError``)
    naming the holder's pid when a live process holds it; a lock left by a dead process is
    taken over. The same process may take it again (a study's runs inside a study)."""
    lock = _lock_path(Path(out_dir))
    lock.parent.mkdir(parents=True, exist_ok=True)
    mine = str(os.getpid())
    for _ in range(3):
        try:
            handle = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            holder = _holder(lock)
            if holder == os.getpid():
                yield lock  # re-entrant: the outer block releases it
                return
            if holder is not None and process_alive(holder):
                raise OutputLocked(f"out_dir {str(out_dir)!r} is being written by process "
                                   f"{holder} (lock {str(lock)!r}); wait for it or stop "
                                   f"it") from None
            lock.unlink(missing_ok=True)  # a dead writer's lock
            continue
        with os.fdopen(handle, "w") as out:
            out.write(mine)
        break
    else:
        raise OutputLocked(f"out_dir {str(out_dir)!r}: could not take the lock "
                           f"{str(lock)!r}")
    try:
        yield lock
    finally:
        if _holder(lock) == os.getpid():
            lock.unlink(missing_ok=True)
