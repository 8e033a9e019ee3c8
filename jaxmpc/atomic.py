"""Writes that are all or nothing: a file or a folder is written beside its target under a
temporary name and renamed into place once complete, so that a failed or killed write never
leaves something that looks complete, and what was there stays until the new one is whole.
Temporaries get the mode the user's umask gives, as ``open()`` would. Only the standard
library is imported here.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import tempfile
from pathlib import Path

from jaxmpc.outputs import process_alive

__all__ = ["atomic_folder", "replace_folder", "save_figure", "sweep_stale", "write_atomic",
           "write_bytes_atomic", "write_text_atomic"]


#: Temporaries are named ``.<name>.tmp-<pid>-<random>`` beside their target: a sweep removes
#: those whose process is gone (killed mid-write), never a live writer's.
_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.tmp-(?P<pid>\d+)-[\w]+(\.old)?$")


def sweep_stale(path: str | Path) -> list[Path]:
    """Remove the temporaries of ``path`` (a file or folder about to be written) that a
    killed writer left beside it; returns what was removed."""
    path = Path(path)
    removed = []
    if not path.parent.is_dir():
        return removed
    for entry in path.parent.iterdir():
        match = _TEMPORARY.match(entry.name)
        if match and match["name"] == path.name and not process_alive(int(match["pid"])):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                entry.unlink(missing_ok=True)
            removed.append(entry)
    return removed


def _umask() -> int:
    """The process's umask (read by setting it and back: there is no other call)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _as_created(path: Path, folder: bool) -> None:
    """Give a temporary the mode ``open()`` / ``mkdir()`` would have given the file or
    folder under the user's umask (``mkstemp`` / ``mkdtemp`` make them private)."""
    os.chmod(path, (0o777 if folder else 0o666) & ~_umask())


def _temporary_prefix(path: Path) -> str:
    return f".{path.name}.tmp-{os.getpid()}-"


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic step (Linux ``renameat2(RENAME_EXCHANGE)``); ``False``
    where the system has no such call."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    errno = ctypes.get_errno()
    if errno in (38, 22, 95):  # ENOSYS, EINVAL, EOPNOTSUPP: not on this system or filesystem
        return False
    raise OSError(errno, os.strerror(errno), str(b))


def replace_folder(temporary: Path, final: Path) -> None:
    """Put the complete folder ``temporary`` at ``final``, replacing what was there. The swap
    is one atomic step where the system has one (Linux), so ``final`` is at every instant the
    old complete folder or the new one; the old one is then removed (a kill before that
    leaves it as a stale temporary, swept by the next write)."""
    if not final.exists():
        os.replace(temporary, final)
        return
    if _exchange(temporary, final):
        shutil.rmtree(temporary, ignore_errors=True)  # the old folder, now at temporary
        return
    old = final.with_name(f"{temporary.name}.old")
    os.replace(final, old)  # without an atomic swap: a moment with no folder at final
    os.replace(temporary, final)
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def atomic_folder(final: str | Path):
    """Write a folder atomically: yields a fresh temporary folder beside ``final``; when the
    block completes it replaces ``final`` whole ([`replace_folder`][jaxmpc.atomic.replace_folder]), when it fails it
    is removed. A killed writer leaves ``final`` as it was; its temporary is swept by the
    next write ([`sweep_stale`][jaxmpc.atomic.sweep_stale])."""
    final = Path(final)
    final.resolve().parent.mkdir(parents=True, exist_ok=True)
    sweep_stale(final)
    temporary = Path(tempfile.mkdtemp(prefix=_temporary_prefix(final),
                                      dir=final.resolve().parent))
    _as_created(temporary, folder=True)
    try:
        yield temporary
        replace_folder(temporary, final)
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise


def write_atomic(path: str | Path, write) -> None:
    """Write the file ``path`` through ``write(handle)`` (binary) on a fresh temporary file
    beside it and a rename, so that a failed or killed write never leaves a file that looks
    complete, and what was there before stays until the new one is whole. The temporary is
    removed when ``write`` fails, and a killed writer's by the next write."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sweep_stale(path)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=_temporary_prefix(path))
    _as_created(Path(temporary), folder=False)
    try:
        with os.fdopen(handle, "wb") as out:
            write(out)
            out.flush()
            os.fsync(out.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically ([`write_atomic`][jaxmpc.atomic.write_atomic])."""
    write_atomic(path, lambda out: out.write(data))


def save_figure(figure, path: str | Path, dpi: int = 110) -> None:
    """Save a matplotlib ``figure`` as a PNG at ``path`` atomically ([`write_atomic`][jaxmpc.atomic.write_atomic])."""
    import io

    image = io.BytesIO()
    figure.savefig(image, format="png", dpi=dpi)
    write_bytes_atomic(path, image.getvalue())


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically ([`write_atomic`][jaxmpc.atomic.write_atomic])."""
    write_bytes_atomic(path, text.encode())
