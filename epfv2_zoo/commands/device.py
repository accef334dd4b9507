"""``--device``: where a command runs its network, resolved once by :func:`resolve_device` for every zoo command.

``auto`` (the default) is the first CUDA GPU when torch sees one, else the CPU; ``cpu``, ``cuda`` and ``cuda:N`` name
one. A device this machine does not have is a one-line ``ValueError`` (exit status 2 in ``epfv2``), raised before any
weights are read. The command loads the network there and moves its inputs there (the streaming tracker moves each
frame to the network's device itself).
"""

from __future__ import annotations

import argparse
import re

DEVICE_HELP = ("where the network runs: auto (default: the first CUDA GPU when there is one, else the CPU), cpu, cuda "
               "or cuda:N")


def add_device(parser: argparse.ArgumentParser, help: str = DEVICE_HELP) -> None:
    """``--device`` into ``args.device`` (a string; :func:`resolve_device` turns it into a ``torch.device``)."""
    parser.add_argument("--device", default="auto", metavar="DEVICE", help=help)


def resolve_device(name: str):
    """The ``torch.device`` that ``--device name`` means (module docstring); ``ValueError`` for an unknown name or a
    device this machine does not have."""
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cpu":
        return torch.device("cpu")
    match = re.fullmatch(r"cuda(?::(\d+))?", name)
    if match is None:
        raise ValueError(f"--device must be auto, cpu, cuda or cuda:N, got {name!r}")
    if not torch.cuda.is_available():
        why = "this torch is a CPU-only build" if torch.version.cuda is None else "torch sees no CUDA GPU"
        raise ValueError(f"--device {name}: CUDA is not available here ({why}); use --device cpu (or auto)")
    count = torch.cuda.device_count()
    if match.group(1) is not None and int(match.group(1)) >= count:
        raise ValueError(f"--device {name}: this machine has {count} CUDA GPU(s), cuda:0 to cuda:{count - 1}")
    return torch.device(name)
