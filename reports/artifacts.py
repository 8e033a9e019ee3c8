"""The committed artifacts the docs render: read, and cited by the command each records.

Every JSON artifact (``benchmarks/*.json``, ``docs/results/*.json``) records the command
that made it (``"command"``); :func:`note` cites it beside a table, so no page keeps a
catalogue of commands. A set of files named by a pattern (``configs/*.json``) names its
command where it is cited.
"""

from __future__ import annotations

import json
from pathlib import Path

from jaxmpc.report import source_note

ROOT = Path(__file__).resolve().parent.parent


def load(relative: str) -> dict:
    """An artifact of the checkout (an absolute path stays itself)."""
    return json.loads((ROOT / relative).read_text())


def command_of(relative: str) -> str:
    """The command an artifact records (an artifact made in steps records ``"commands"``, in
    order: joined by ``"; "``)."""
    artifact = load(relative)
    command = artifact.get("command") or "; ".join(artifact.get("commands", ()))
    if not command:
        raise ValueError(f"{relative} records no command: every artifact the docs cite must")
    return command.strip()


def note(*paths: str, command: str | None = None, commands_of: tuple = ()) -> str:
    """Where a table comes from: ``paths`` and the commands that made them (``command``; by
    default those recorded by ``commands_of``, or else by every path, each once)."""
    if command is None:
        commands = dict.fromkeys(command_of(p) for p in (commands_of or paths))
        command = "; ".join(commands)
    return source_note(*paths, command=command)


def measured(bench: dict, path: str) -> str:
    """A speed table's last lines: on what machine, under what load (the 1-minute load
    average; older artifacts store it alone), from which artifact and command."""
    start, end = (v[0] if isinstance(v, list) else v
                  for v in (bench["load_average"]["start"], bench["load_average"]["end"]))
    return (f"{bench['machine']}; load average {start:.2f} at the start, "
            f"{end:.2f} at the end." + note(path))


def reproduce(*paths: str, extra: tuple[str, ...] = ()) -> str:
    """A page's Reproduce block: the commands that made ``paths`` (each once, in order), then
    ``extra`` commands of artifacts that record none (a set of files named by a pattern)."""
    commands = dict.fromkeys([*(command_of(p) for p in paths), *extra])
    return "```bash\n" + "\n".join(commands) + "\n```\n"
