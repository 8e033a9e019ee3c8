"""The package version, in a leaf module so that any layer may read it."""

import functools

__version__ = "0.1.0"


@functools.cache  # the source this process imported: read once, not per run or reuse check
def code_version() -> str:
    """A fingerprint of the package's source (``<version>+<12 hex digits>`` of a SHA-256 over
    every ``.py`` file, in path order): results record it, and a study reuses an earlier run
    only when both its config and this fingerprint are the same."""
    import hashlib
    from pathlib import Path

    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return f"{__version__}+{digest.hexdigest()[:12]}"
