"""Where an export runs: on the model's device, float32 to the letter, compared on the CPU.

The exporter traces the model where its parameters are (``epfv2 export --device``) and the check computes its eager
reference there, beside onnxruntime's CPU provider. Two things keep that device out of the result:

* :func:`exact_float32` turns TF32 off (``torch.backends.cuda.matmul.allow_tf32`` and
  ``torch.backends.cudnn.allow_tf32``, restored afterwards) while the trace and the check run: TF32 convolutions and
  matrix products alone differ from float32 by more than the check's 1e-4, and the exporter's constant folding
  computes the folded constants with the device's arithmetic;
* :func:`to_numpy` brings every tensor to the CPU before onnxruntime reads it or the check compares it.

The exported graph carries no device: its weights are copied out of the traced parameters.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import torch
from torch import nn


def model_device(model: nn.Module) -> torch.device:
    """The device of ``model``'s parameters (the CPU for a model without any)."""
    param = next(model.parameters(), None)
    return torch.device("cpu") if param is None else param.device


@contextlib.contextmanager
def exact_float32() -> Iterator[None]:
    """No TF32 in CUDA matrix products and cuDNN convolutions inside the block; the flags as they were afterwards
    (a no-op on the CPU, where there is no TF32)."""
    matmul, cudnn = torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32
    torch.backends.cuda.matmul.allow_tf32 = torch.backends.cudnn.allow_tf32 = False
    try:
        yield
    finally:
        torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32 = matmul, cudnn


def to_numpy(x: torch.Tensor) -> np.ndarray:
    """``x`` as a CPU numpy array (what onnxruntime takes), wherever it lies."""
    return x.detach().cpu().numpy()
