"""Broadcasting of shapes without tensors, for the per-frame checks of the streaming step.

``torch.broadcast_shapes`` goes through ``torch._refs`` and costs about 40 us a call on this kind of CPU; the decoder
step made three calls, and replacing them made it 1.04x faster (``docs/results/decoder_step.md``).
:func:`broadcast_shape` is the same rule on tuples,
tested against ``torch.broadcast_shapes`` (``tests/test_shapes.py``). While tracing (ONNX export) it defers to
``torch.broadcast_shapes``, which keeps a traced batch dimension dynamic in the graph.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


def broadcast_shape(*shapes: Sequence[int]) -> tuple[int, ...]:
    """The shape the ``shapes`` broadcast to (NumPy / torch rules); ``RuntimeError`` (as ``torch.broadcast_shapes``)
    when they do not broadcast."""
    if torch.jit.is_tracing():
        return torch.broadcast_shapes(*shapes)
    out: list = []
    for shape in shapes:
        shape = tuple(shape)
        if len(shape) > len(out):
            out = [1] * (len(shape) - len(out)) + out
        offset = len(out) - len(shape)
        for i, d in enumerate(shape):
            current = out[offset + i]
            if d == 1 or d == current:
                continue
            if current != 1:
                raise RuntimeError(f"shapes {[tuple(s) for s in shapes]} do not broadcast (dimension {offset + i}: "
                                   f"{current} against {d})")
            out[offset + i] = d
    return tuple(out)
