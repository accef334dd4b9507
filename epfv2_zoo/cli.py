"""The ``epfv2`` console script.

``fit / validate / test / predict`` go to LightningCLI (the training layer, imported only for them);
every other subcommand is a zoo command: a module ``epfv2_zoo.commands.<name>`` exposing
``add_arguments(parser)`` and ``run(args) -> int``, with its one-line help in :data:`ZOO_COMMANDS`. Only the command
being run is imported, so ``epfv2 info`` never pays for Lightning and ``epfv2 --help`` imports no command at all.

``epfv2 --version`` prints the package version; ``python -m epfv2_zoo`` is ``epfv2``. The zoo commands share one
grammar (``--model NAME``, ``--device``, ``--quiet``, ``--image-size H W``, ``--split val``):
:mod:`epfv2_zoo.commands.flags` and :mod:`epfv2_zoo.commands.device`.

Errors a user can cause (bad arguments, missing files, unknown names, a rig that does not fit, an optional extra not
installed: ``ValueError``, ``OSError``, the hub's ``HubError``, ``MissingExtraError``, argparse / jsonargparse errors) end as ONE line on stderr, ``epfv2 CMD: error:
...``, and exit status 2. ``--debug`` (anywhere on the command line) or ``EPFV2_DEBUG=1`` shows the traceback
instead. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
from collections.abc import Sequence

#: LightningCLI subcommands, handled by ``epfv2_zoo.train.cli``.
LIGHTNING_COMMANDS = ("fit", "validate", "test", "predict")
#: What ``--config`` takes, said above LightningCLI's own help (which calls it a path).
CONFIG_NOTE = ("--config takes a packaged recipe's name (`epfv2 info --recipes` lists them, e.g. synthetic_small) or a "
               "YAML file; several --config compose, later ones on top (overlays/gpu_fast, ...)")

#: Zoo subcommands in the order ``--help`` lists them, with their one-line help.
ZOO_COMMANDS: dict[str, str] = {
    "demo": "Run the bundled model on a held-out synthetic sequence: metrics beside the mean pose and the blank-image "
            "probe, PNG, GIF and report (--train: train a model first).",
    "track": "Run a model on your own recording (frames + rig + headset poses): a predictions file (.npz / .json) and, "
             "with --viz, overlays and a 3D plot.",
    "evaluate": "Score weights on the synthetic test split beside the blank-image probe and the mean-pose baseline.",
    "info": "Print a model's parameters per part and FLOPs per frame (torch FLOP counter) beside the paper's figures; "
            "--list, --zoo and --recipes list the architectures, weights and training recipes.",
    "calibrate": "Fit a camera rig (intrinsics + headset_from_camera per camera) to a dataset's 3D-2D joint pairs.",
    "prepare": "Decode and resize a dataset (EgoBody3M, Ego4View-Syn, the synthetic rig, a frame folder) once into "
               "litdata shards for training at scale (resumable, parallel).",
    "synth": "Render synthetic sequences to disk in the EgoBody3M layout (images + JSON + rig + splits), or a preview "
             "PNG.",
    "publish": "Turn a training checkpoint into a Hub repo folder (weights, config, rig, model card); optionally push "
               "it.",
    "export": "Export a model to ONNX (clip, stream, split encoder / decoder; dynamic batch), checked by onnxruntime.",
    "bench": "Run a benchmark: latency (per-frame streaming latency beside the paper's table) or ablations (the "
             "paper's ablations on the synthetic rig).",
    "viz": "Draw a prediction file (.npz), or a model run on a synthetic sequence: per-frame summary PNGs "
           "(views + 3D + uncertainty) and a GIF.",
}


def _module_exists(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # a parent package is missing
        return False


def _available_zoo_commands() -> list[str]:
    return [c for c in ZOO_COMMANDS if _module_exists(f"epfv2_zoo.commands.{c}")]


def _lightning_available() -> bool:
    return _module_exists("epfv2_zoo.train.cli")


class UsageError(Exception):
    """A bad command line (what argparse reports), carried to :func:`main` as one line."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error becomes :class:`UsageError` (one line in :func:`main`), not usage + exit."""

    def error(self, message: str):  # type: ignore[override]
        raise UsageError(message)


def _usage_errors() -> tuple[type[BaseException], ...]:
    """Errors that mean a bad command line: argparse's (as :class:`UsageError`) and jsonargparse's (LightningCLI)."""
    try:
        from jsonargparse import ArgumentError
    except ImportError:  # pragma: no cover - a build without the training layer
        return (UsageError,)
    return (UsageError, ArgumentError)


def _user_errors() -> tuple[type[BaseException], ...]:
    """Errors a user can cause (module docstring)."""
    from epfv2_zoo.errors import MissingExtraError

    errors: list[type[BaseException]] = [*_usage_errors(), ValueError, OSError, MissingExtraError]
    try:
        from epfv2_zoo.hub.errors import HubError

        errors.append(HubError)
    except ImportError:  # pragma: no cover - a build without the hub layer
        pass
    return tuple(errors)


def build_parser(selected: str | None = None) -> argparse.ArgumentParser:
    """The ``epfv2`` parser; only the ``selected`` zoo command's module is imported and given its arguments."""
    from epfv2_zoo import __version__

    parser = _Parser(
        prog="epfv2",
        description="EgoPoseFormer v2 model zoo: egocentric 3D body tracking from headset cameras.",
    )
    parser.add_argument("--version", action="version", version=f"epfv2_zoo {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    if _lightning_available():
        for name in LIGHTNING_COMMANDS:
            sub.add_parser(name, help=f"LightningCLI {name} (see `epfv2 {name} --help`)", add_help=False)
    for name in _available_zoo_commands():
        if name != selected:
            sub.add_parser(name, help=ZOO_COMMANDS[name])
            continue
        module = importlib.import_module(f"epfv2_zoo.commands.{name}")
        p = sub.add_parser(name, help=ZOO_COMMANDS[name], description=ZOO_COMMANDS[name])
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``epfv2 ARGV``; the exit status (2 for a user error: module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv or os.environ.get("EPFV2_DEBUG", "") not in ("", "0")
    argv = [a for a in argv if a != "--debug"]
    command = argv[0] if argv and not argv[0].startswith("-") else None
    try:
        return _dispatch(argv)
    except KeyboardInterrupt:
        print(f"epfv2 {command or ''}: interrupted".replace("  ", " "), file=sys.stderr)
        return 130
    except _user_errors() as err:
        if debug:
            raise
        message = " ".join(str(err).split()) or type(err).__name__
        prog = f"epfv2 {command}" if command in (*LIGHTNING_COMMANDS, *ZOO_COMMANDS) else "epfv2"
        hint = f"see `{prog} --help`" if isinstance(err, _usage_errors()) else "--debug shows the traceback"
        print(f"{prog}: error: {message} ({hint})", file=sys.stderr)
        return 2


def _dispatch(argv: list[str]) -> int:
    """Run the command; the import of an extra that is not installed (Lightning for ``fit``, litdata for ``prepare``,
    onnxruntime for ``export`` ...) becomes the one-line :class:`~epfv2_zoo.errors.MissingExtraError`."""
    from epfv2_zoo.errors import missing_extra

    try:
        return _run_command(argv)
    except ImportError as err:
        missing = missing_extra(err)
        if missing is None:
            raise
        raise missing from err


def _run_command(argv: list[str]) -> int:
    if argv and argv[0] in LIGHTNING_COMMANDS and _lightning_available():
        from epfv2_zoo.train.cli import run_lightning_cli

        if "-h" in argv or "--help" in argv:
            print(f"epfv2 {argv[0]}: {CONFIG_NOTE}\n")
        return run_lightning_cli(argv)
    parser = build_parser(argv[0] if argv and argv[0] in ZOO_COMMANDS else None)
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 0
    from epfv2_zoo.commands.flags import hub_progress_bars

    with hub_progress_bars(enabled=not getattr(args, "quiet", False)):  # --quiet: the Hub's download bars too
        return int(args._run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
