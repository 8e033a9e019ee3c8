"""The ``jaxmpc`` command: run a setting, judge it in a study, list the built-in settings,
start a new plant. What it does and promises is [`DESCRIPTION`][jaxmpc.cli.DESCRIPTION], its ``--help``; its
arguments are declared once ([`COMMON`][jaxmpc.cli.COMMON], [`CONFIGURED`][jaxmpc.cli.CONFIGURED], [`COMMAND_ARGUMENTS`][jaxmpc.cli.COMMAND_ARGUMENTS]).
Only this module speaks of flags: the library's errors name its arguments, said here as
flags ([`FLAGS`][jaxmpc.cli.FLAGS])."""

from __future__ import annotations

import argparse
import shlex
import sys
import tomllib
from pathlib import Path

from jaxmpc._version import __version__

EXAMPLES = {
    "run": "example: jaxmpc run paper_dof2 --out runs/paper_dof2\n"
           "         jaxmpc run my_plant/config.toml --set closed_loop.t_final=5",
    "list": "example: jaxmpc list",
    "new": "example: jaxmpc new my_plant && jaxmpc run my_plant/config.toml",
}
EXAMPLES["study"] = ("example: jaxmpc study beyond_steady --data-seeds 5 6 7 8 --workers 2\n"
                     "         jaxmpc study studies/beyond_steady/beyond_steady_aligned.toml "
                     "--keep-from docs/results/beyond_steady_aligned_study.json")
TEMPLATES = Path(__file__).resolve().parent / "templates"


def _value(text: str):
    """A ``--set`` value: a TOML value (``3``, ``0.5``, ``true``, ``[0, 10]``, ``"a"``), else
    the text as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_changes(pairs) -> dict:
    changes = {}
    for pair in pairs or ():
        key, sep, value = pair.partition("=")
        if not sep or "." not in key:
            raise ValueError(f"--set {pair!r}: expected section.key=value")
        changes[key.strip()] = _value(value.strip())
    return changes


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line (``jaxmpc: error: ...``), as every other
    failure of the command."""

    def error(self, message):
        command = self.prog.removeprefix("jaxmpc").strip()
        where = f"jaxmpc {command} --help" if command else "jaxmpc --help"
        self.exit(2, f"jaxmpc: error: {' '.join(message.split())} ({where})\n")


def parser() -> argparse.ArgumentParser:
    """The ``jaxmpc`` command line (the CLI reference page is generated from it)."""
    return command_parsers()[0]


#: What ``jaxmpc --help`` says first (plain text: a terminal shows no markup).
DESCRIPTION = """\
Run a setting, judge it in a study, list the built-in settings, start a new plant.

A config is a TOML file or a built-in setting's name (jaxmpc list). The whole config is
checked against its plant before any data are generated. Every failure is one line on
stderr with exit status 2 (--debug shows the traceback). Results are written to a temporary
folder and moved into place when complete; an --out folder that holds files is replaced
only with --force, and never when it is, or holds, the folder of an input. A study resumes
into its --out folder: a run complete there with the same config is reused, unless --fresh."""

#: The arguments, each declared once as ``(flags, add_argument options)``: the parsers are
#: built from them and the command-line reference page is rendered from them
#: (``reports/reference.py``). ``common``: every command; ``configured``: the
#: commands that read a config.
COMMON = [
    (("--debug",), dict(action="store_true", default=argparse.SUPPRESS,
                        help="show the traceback of a failure instead of one line")),
]
CONFIGURED = [
    (("config",), dict(help="a TOML config file or a built-in setting's name (jaxmpc list)")),
    (("--set",), dict(action="append", metavar="KEY=VALUE",
                      help="override one key of the config (repeatable), e.g. "
                           "excitation.n_samples=5000")),
    (("--cpu-devices",), dict(type=int, default=None, metavar="N",
                              help="JAX CPU devices the closed loop shards its scenarios over "
                                   "(0: one per core; default: the config's [closed_loop] "
                                   "cpu_devices)")),
    (("--no-plots",), dict(action="store_true", help="skip the PNG figures")),
]
#: The top level's own argument.
TOP = [(("--version",), dict(action="version", version=f"jaxmpc {__version__}",
                             help="show the version and exit"))]
#: ``{command: (what it does, reads a config, its own arguments, one-of groups)}``.
COMMAND_ARGUMENTS = {
    "run": ("excite, learn, fit and run the batched closed loop of a config", True, [
        (("--out",), dict(default=None, help="output folder (default: runs/<name>)")),
        (("--force",), dict(action="store_true",
                            help="replace an --out folder that already holds files")),
    ], []),
    "study": ("a config's [study]: variants x data seeds x initial states", True, [
        (("--out",), dict(default=None, help="output folder (default: runs/<name>_study)")),
        (("--fresh",), dict(action="store_true",
                            help="rerun every run instead of reusing complete ones in --out")),
        (("--variants",), dict(nargs="+", metavar="NAME",
                               help="run only these variants (and report those complete in "
                                    "--out or in --keep-from)")),
        (("--data-seeds",), dict(type=int, nargs="+", metavar="SEED",
                                 help="run on these data seeds instead of [study] data_seeds")),
        (("--keep-from",), dict(type=Path, metavar="PATH",
                                help="report the variants of this earlier study JSON that the "
                                     "config would run exactly, instead of running them")),
        # --reference-from: its earlier name, which recorded commands use.
        (("--yardstick-from", "--reference-from"), dict(
            type=Path, metavar="PATH", help="report the perfect-model yardstick of this earlier "
                                            "study JSON, when it was run on the same states "
                                            "and windows")),
        (("--artifact",), dict(type=Path, metavar="PATH",
                               help="also write the study JSON here (and its figure beside "
                                    "it)")),
    ], [[
        (("--workers",), dict(type=int, metavar="N",
                              help="run the (variant, seed) runs on N local worker processes "
                                   "(Dask)")),
        (("--scheduler",), dict(metavar="ADDRESS",
                                help="run them on a running Dask cluster, e.g. "
                                     "tcp://host:8786")),
    ]]),
    "list": ("the built-in settings, one line each", False, [], []),
    "new": ("write NAME/plant.py and NAME/config.toml: a plant of your own to edit, runnable "
            "as written", False, [
                (("name",), dict(help="the folder to create (and the config's name)")),
            ], []),
}


def arguments_of(command: str | None) -> list[tuple[tuple[str, ...], dict]]:
    """Every argument of ``command`` (``None``: the top level), its own and its parents'."""
    if command is None:
        return COMMON + TOP
    _, configured, own, groups = COMMAND_ARGUMENTS[command]
    return COMMON + (CONFIGURED if configured else []) + own + [a for g in groups for a in g]


def _add(parser, arguments) -> None:
    for flags, options in arguments:
        parser.add_argument(*flags, **options)


def command_parsers() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The ``jaxmpc`` parser and ``{command: its parser}``, built from [`COMMON`][jaxmpc.cli.COMMON],
    [`CONFIGURED`][jaxmpc.cli.CONFIGURED] and [`COMMAND_ARGUMENTS`][jaxmpc.cli.COMMAND_ARGUMENTS]."""
    # --debug before or after the command (SUPPRESS: a command's default must not undo the
    # top level's).
    common = _Parser(add_help=False)
    _add(common, COMMON)
    configured = _Parser(add_help=False, parents=[common])
    _add(configured, CONFIGURED)
    parser = _Parser(prog="jaxmpc", description=DESCRIPTION, parents=[common],
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    _add(parser, TOP)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    commands = {}
    for name, (help, reads_config, own, groups) in COMMAND_ARGUMENTS.items():
        command = sub.add_parser(name, help=help, description=help, epilog=EXAMPLES[name],
                                 parents=[configured if reads_config else common],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
        _add(command, own)
        for group in groups:
            _add(command.add_mutually_exclusive_group(), group)
        commands[name] = command
    return parser, commands


#: The library's argument names that lead an error message, as this command's flags.
FLAGS = {"workers / scheduler": "--workers / --scheduler", "out_dir": "--out",
         "workers": "--workers", "scheduler": "--scheduler", "artifact": "--artifact",
         "data_seeds": "--data-seeds", "variants": "--variants",
         "yardstick_from": "--yardstick-from", "keep_from": "--keep-from"}


def _as_flags(message: str) -> str:
    """An error message of the library with its argument names said as this command's
    flags (only the command line speaks of flags)."""
    for name, flag in FLAGS.items():
        if message.startswith(name) and message[len(name):len(name) + 1] in (" ", ":"):
            message = flag + message[len(name):]
            break
    return message.replace("replace it (force)", "pass --force to replace it")


def _precheck(args, out_default: str) -> Path:
    """What can be judged before any numerical library is imported: the config's files
    (its base chain and factory files), the output folder against them, the counts of
    devices and workers, the scheduler's address and the JSON files named. Returns the
    output folder."""
    from jaxmpc._checks import MAX_CPU_DEVICES, capped_int
    from jaxmpc.config_files import config_chain, config_path, factory_files
    from jaxmpc.outputs import check_output_folder

    if args.cpu_devices is not None:
        capped_int(args.cpu_devices, "--cpu-devices", MAX_CPU_DEVICES)
    path = config_path(args.config)
    table, files = config_chain(path)
    changes = parse_changes(args.set)
    name = changes.get("name", table.get("name", "experiment"))
    inputs = files + factory_files(table, path.resolve().parent)
    out = Path(args.out) if args.out else Path("runs") / out_default.format(name=name)
    if args.command == "study":
        from jaxmpc.study_cluster import check_scheduler, check_workers

        check_workers(args.workers)
        check_scheduler(args.scheduler)
        return check_output_folder(out, inputs, resume=True)
    return check_output_folder(out, inputs, replace=args.force)


def _load(args):
    """The config of ``args``, with ``--set`` applied: read and checked without JAX, so that
    a bad key or value is refused before JAX is imported."""
    from jaxmpc.config import load_config

    config = load_config(args.config)
    changes = parse_changes(args.set)
    return config.with_values(changes) if changes else config


def _use_cores(args, config) -> None:
    """Set up the CPU devices of ``--cpu-devices`` or the config, before the process's first
    JAX computation (this imports JAX)."""
    from jaxmpc.closed_loop import use_cpu_cores

    n = args.cpu_devices if args.cpu_devices is not None else config.closed_loop.cpu_devices
    use_cpu_cores(n or None)


def _summary(path: Path | None, flag: str, required: tuple[str, ...]) -> dict | None:
    """The study summary of the JSON file ``path`` (``None``: none), with the keys its use
    needs (checked before any run)."""
    from jaxmpc.loaders import read_json_table

    return None if path is None else read_json_table(path, flag, required)


def _run(args) -> int:
    out = _precheck(args, "{name}")
    config = _load(args)
    _use_cores(args, config)
    from jaxmpc.experiment import run_experiment, run_sweep
    from jaxmpc.pipeline import prepare

    if config.sweep.parameter:
        for cfg in config.sweep_configs():
            prepare(cfg)
        run_sweep(config, out, plots=not args.no_plots, force=args.force)
    else:
        run_experiment(prepare(config), out, plots=not args.no_plots, force=args.force)
    return 0


def _study(args, yardstick_run=None) -> int:
    out = _precheck(args, "{name}_study")
    keep_from = _summary(args.keep_from, "--keep-from", ("format", "config", "variants"))
    yardstick_from = _summary(args.yardstick_from, "--yardstick-from",
                              ("perfect_model", "initial_states", "windows"))
    config = _load(args)
    from jaxmpc.study_family import chosen_runs

    chosen_runs(config, args.variants, args.data_seeds)  # refused before JAX is imported
    _use_cores(args, config)
    from jaxmpc.study import study

    study(config, out, variants=args.variants, data_seeds=args.data_seeds,
          keep_from=keep_from, yardstick_from=yardstick_from,
          yardstick_run=yardstick_run, artifact=args.artifact, resume=not args.fresh,
          plots=not args.no_plots, workers=args.workers, scheduler=args.scheduler,
          command=args.command_line)
    return 0


def _list(args) -> int:
    from jaxmpc.config_files import builtin_settings, describe

    settings = builtin_settings()
    width = max(map(len, settings))
    for name, path in settings.items():
        print(f"{name:<{width}}  {describe(path)}")
    return 0


def _new(args) -> int:
    folder = Path(args.name)
    name = folder.name
    if not name or not name.replace("_", "").replace("-", "").isalnum():
        raise ValueError(f"new: NAME must be letters, digits, '_' or '-'; got {args.name!r}")
    if folder.exists():
        raise ValueError(f"new: {str(folder)!r} already exists; choose another NAME")
    from jaxmpc.atomic import write_text_atomic

    folder.mkdir(parents=True)
    write_text_atomic(folder / "plant.py", (TEMPLATES / "plant.py").read_text())
    write_text_atomic(folder / "config.toml",
                      (TEMPLATES / "config.toml").read_text().replace("{name}", name))
    print(f"wrote {folder / 'plant.py'} and {folder / 'config.toml'}; run: "
          f"jaxmpc run {folder / 'config.toml'}")
    return 0


COMMANDS = {"run": _run, "study": _study, "list": _list, "new": _new}


def _describe_setting_in_help(argv: list[str], commands: dict) -> None:
    """``jaxmpc run NAME --help``: the help of ``run`` opens its epilog with NAME's summary
    (a built-in setting's or a config file's leading comment)."""
    if not ({"-h", "--help"} & set(argv)) or not argv or argv[0] not in ("run", "study"):
        return
    named = [a for a in argv[1:] if not a.startswith("-")]
    if not named:
        return
    from jaxmpc.config_files import config_path, describe

    try:
        summary = describe(config_path(named[0]))
    except (OSError, ValueError):
        return
    command = commands[argv[0]]
    command.epilog = f"{named[0]}: {summary or '(no summary)'}\n\n{command.epilog}"


def main(argv: list[str] | None = None, yardstick_run=None) -> int:
    """The command line (``argv``: its arguments, default ``sys.argv[1:]``); returns the exit
    status. ``yardstick_run``: a perfect-model yardstick for ``study`` (see
    [`jaxmpc.study.study`][jaxmpc.study.study]), for scripts that bring one."""
    argv = sys.argv[1:] if argv is None else list(argv)
    top, commands = command_parsers()
    _describe_setting_in_help(argv, commands)
    args = top.parse_args(argv)
    args.command_line = shlex.join(["jaxmpc", *argv])  # what an artifact records of its run
    try:
        if args.command == "study":
            return _study(args, yardstick_run)
        return COMMANDS[args.command](args)
    except BrokenPipeError:  # the reader went away (`jaxmpc list | head`): nothing to say
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("jaxmpc: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # noqa: BLE001  (a tool: every failure is one line)
        if getattr(args, "debug", False):
            raise
        kind = "" if isinstance(err, ValueError) else f"{type(err).__name__}: "
        message = _as_flags(" ".join(str(err).split())) or type(err).__name__
        print(f"jaxmpc: error: {kind}{message} (--debug shows the traceback)",
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
