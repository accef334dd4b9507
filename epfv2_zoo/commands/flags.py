"""The zoo commands' one grammar: the flags every command spells the same way, and the old spellings that keep working
for one release with a one-line notice.

* ``--model NAME``: the weights (or a registered architecture) the command runs. Always a flag, never positional, so
  that a command can take other positionals (``track RECORDING``) and the spelling is the same everywhere; the old
  positional of ``evaluate`` / ``export`` / ``info`` is a deprecated alias (:func:`add_model`).
* ``--image-size H W`` in pixels (``--height`` / ``--width`` are deprecated aliases of one of its two numbers).
* ``--quiet``: no progress output, huggingface_hub's download and upload bars included (:func:`hub_progress_bars`;
  ``--no-progress`` is a deprecated alias).
* ``--split``: the zoo's split names (``train``, ``val``, ``test``, ...); ``validation`` is a deprecated alias of
  ``val`` (:func:`add_split`). Readers of datasets whose files say ``validation`` translate it themselves.
* ``--device``: :mod:`epfv2_zoo.commands.device`.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator

#: The weights ``epfv2 demo`` and ``epfv2 track`` run without ``--model`` (bundled inside the package): the zoo's
#: default, EPFv2 MobileNetV4-S at 4 x 128 x 160, the one that meets the image-reliance goals
#: (docs/results/weights.md, sixth round).
DEFAULT_WEIGHTS = "epfv2-mnv4s.synth"
#: Old split names -> the zoo's.
RENAMED_SPLITS = {"validation": "val"}


def _notice(parser: argparse.ArgumentParser, old: str, new: str) -> None:
    print(f"{parser.prog}: {old} is deprecated and will be removed in the next release; use {new}", file=sys.stderr)


class DeprecatedAlias(argparse.Action):
    """An old flag spelling: stores into the new flag's ``dest`` and prints one line naming the new spelling.

    ``nargs=0`` (an old switch) stores ``const``; ``index`` stores the value as that item of a list-valued ``dest``
    (``--height`` is item 0 of ``--image-size``), the other items staying as they were (None when unset).
    """

    def __init__(self, option_strings, dest, new: str, index: int | None = None, size: int = 2, **kwargs):
        self.new, self.index, self.size = new, index, size
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        _notice(parser, option_string, self.new)
        value = self.const if self.nargs == 0 else values
        if self.index is not None:
            value, item = list(getattr(namespace, self.dest) or [None] * self.size), value
            value[self.index] = item
        setattr(namespace, self.dest, value)


def add_deprecated(parser: argparse.ArgumentParser, old: str, new: str, dest: str, **kwargs) -> None:
    """Accept ``old`` as a hidden alias of the flag ``new`` (whose value lands in ``dest``); ``kwargs`` as for
    :class:`DeprecatedAlias` and ``add_argument`` (``nargs=0, const=True`` for an old switch)."""
    parser.add_argument(old, dest=dest, action=DeprecatedAlias, new=new, help=argparse.SUPPRESS, **kwargs)


class _OldPositional(argparse.Action):
    """The old positional spelling of ``--model``: the value goes to ``args.model`` with a notice; giving both is an
    error."""

    def __call__(self, parser, namespace, values, option_string=None):
        if values is None:  # argparse calls an absent optional positional too
            return
        _notice(parser, f"the positional {self.metavar}", f"--model {values}")
        if namespace.model not in (None, values):
            parser.error(f"the model is given twice ({values!r} and --model {namespace.model!r}): give --model only")
        namespace.model = values


class _Model(argparse.Action):
    """``--model``, refusing a second, different value from the old positional (given in either order)."""

    def __call__(self, parser, namespace, values, option_string=None):
        if namespace.model not in (None, values):
            parser.error(f"the model is given twice ({namespace.model!r} and --model {values!r}): give --model only")
        namespace.model = values


def add_model(parser: argparse.ArgumentParser, help: str, default: str | None = None,
              old_positional: str | None = None, **kwargs) -> None:
    """``--model NAME`` into ``args.model``. ``old_positional`` (its metavar) also accepts the command's old positional
    spelling, deprecated: then ``--model`` cannot be ``required`` in argparse, and the command checks
    :func:`require_model`."""
    if old_positional is None:
        parser.add_argument("--model", default=default, metavar="NAME", help=help, **kwargs)
        return
    parser.add_argument("--model", default=default, metavar="NAME", action=_Model, help=help, **kwargs)
    parser.add_argument("_old_model", nargs="?", metavar=old_positional, default=None, action=_OldPositional,
                        help=argparse.SUPPRESS)


def require_model(args: argparse.Namespace, what: str) -> str:
    """``args.model``; ``ValueError`` saying what ``--model`` takes when it is missing."""
    if not args.model:
        raise ValueError(f"--model is required: {what}")
    return args.model


def add_image_size(parser: argparse.ArgumentParser, help: str, old_height_width: bool = False, **kwargs) -> None:
    """``--image-size H W`` (pixels) into ``args.image_size``; ``old_height_width`` also accepts the deprecated
    ``--height H`` / ``--width W`` (each one of the two; :func:`image_size` fills the other)."""
    parser.add_argument("--image-size", type=int, nargs=2, metavar=("H", "W"), help=help, **kwargs)
    if old_height_width:
        add_deprecated(parser, "--height", "--image-size H W", dest="image_size", index=0, type=int)
        add_deprecated(parser, "--width", "--image-size H W", dest="image_size", index=1, type=int)


def image_size(args: argparse.Namespace, default) -> tuple[int, int]:
    """``(H, W)`` from ``--image-size`` (or the old ``--height`` / ``--width``), ``default``'s where unset;
    ``ValueError`` for a size that is not positive."""
    given = args.image_size or [None, None]
    size = tuple(int(d if g is None else g) for g, d in zip(given, default))
    if min(size) < 1:
        raise ValueError(f"--image-size must be two positive numbers of pixels (H W), got {size[0]} {size[1]}")
    return size


def add_quiet(parser: argparse.ArgumentParser, help: str = "no progress bar", old_no_progress: bool = False) -> None:
    """``--quiet`` into ``args.quiet``; ``old_no_progress`` also accepts the deprecated ``--no-progress``."""
    parser.add_argument("--quiet", action="store_true", help=help)
    if old_no_progress:
        add_deprecated(parser, "--no-progress", "--quiet", dest="quiet", nargs=0, const=True)


class _Split(argparse.Action):
    """``--split``: an old split name (:data:`RENAMED_SPLITS`) becomes the zoo's, with a notice."""

    def __call__(self, parser, namespace, values, option_string=None):
        if values in RENAMED_SPLITS:
            _notice(parser, f"{option_string} {values}", f"{option_string} {RENAMED_SPLITS[values]}")
            values = RENAMED_SPLITS[values]
        setattr(namespace, self.dest, values)


def add_split(parser: argparse.ArgumentParser, help: str, default: str, choices: tuple[str, ...] | None = None) -> None:
    """``--split NAME`` into ``args.split``: one of ``choices`` (None: checked by the data layer), and the old names of
    :data:`RENAMED_SPLITS` with a notice."""
    accepted = None if choices is None else (*choices, *(old for old, new in RENAMED_SPLITS.items() if new in choices))
    metavar = "{" + ",".join(choices) + "}" if choices else "NAME"
    parser.add_argument("--split", default=default, choices=accepted, metavar=metavar, action=_Split, help=help)


@contextlib.contextmanager
def hub_progress_bars(enabled: bool) -> Iterator[None]:
    """huggingface_hub's progress bars off inside the block unless ``enabled``; as they were afterwards."""
    from huggingface_hub.utils import are_progress_bars_disabled, disable_progress_bars, enable_progress_bars

    turn_off = not enabled and not are_progress_bars_disabled()
    if turn_off:
        disable_progress_bars()
    try:
        yield
    finally:
        if turn_off:
            enable_progress_bars()
