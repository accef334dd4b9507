"""Weights on disk: safetensors only (never pickle), loaded strictly with every mismatch named."""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from pathlib import Path

import torch
from torch import nn

from epfv2_zoo.hub.errors import RepoFormatError, WeightsMismatchError
from epfv2_zoo.hub.repo_config import WEIGHTS_DTYPES, check_weights_dtype
from epfv2_zoo.models.state_dict import describe_problems, listing, state_dict_problems


def load_state_checked(model: nn.Module, state: Mapping[str, torch.Tensor], source: str, strict: bool = True) -> None:
    """Load ``state`` into ``model``; :class:`WeightsMismatchError` listing missing / unexpected keys and shapes.

    ``strict=False`` tolerates missing / unexpected keys (with a warning naming them) but never shape mismatches.
    """
    missing, unexpected, shapes = state_dict_problems(model.state_dict(), state)
    if shapes or (strict and (missing or unexpected)):
        raise WeightsMismatchError(
            f"the weights in {source} do not fit the architecture of its config: "
            + describe_problems(missing, unexpected, shapes)
            + ". The config and the weights come from different models (or an incompatible epfv2_zoo version).")
    if missing or unexpected:
        warnings.warn(f"strict=False: {source}: ignored {len(unexpected)} unexpected keys ({listing(unexpected)}); "
                      f"{len(missing)} parameters keep their initial values ({listing(missing)})", stacklevel=3)
    model.load_state_dict(dict(state), strict=strict)


def save_weights(model: nn.Module, path: str | Path, dtype: str = WEIGHTS_DTYPES[0]) -> None:
    """Write ``model.state_dict()`` to ``path`` as safetensors (CPU, contiguous), its floating-point tensors stored
    as ``dtype`` (one of :data:`~epfv2_zoo.hub.repo_config.WEIGHTS_DTYPES`; integer buffers keep theirs)."""
    from safetensors.torch import save_file

    store = getattr(torch, check_weights_dtype(dtype))
    state = {k: v.detach().to("cpu", store if v.is_floating_point() else v.dtype).contiguous()
             for k, v in model.state_dict().items()}
    # One metadata key: safetensors writes its metadata map in hash order, so two keys would make the bytes (and
    # the sha256 a record pins) differ between two publishes of the same weights. config.json holds the format.
    save_file(state, str(path), metadata={"format": "pt"})
    os.chmod(path, 0o644)  # safetensors creates the file 0600; a bundled or uploaded file must be world-readable


def read_weights(path: str | Path, map_location: str | torch.device = "cpu",
                 dtype: str | None = None) -> dict[str, torch.Tensor]:
    """Read a safetensors state dict; :class:`RepoFormatError` when the file is not safetensors, or when ``dtype``
    (what its ``config.json`` states) is given and a floating-point tensor is stored otherwise."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    try:
        state = load_file(str(path), device=str(map_location))
    except (SafetensorError, OSError) as e:
        raise RepoFormatError(f"{path}: not a readable safetensors file ({e})") from None
    if dtype is not None:
        wrong = sorted(k for k, v in state.items() if v.is_floating_point() and v.dtype != getattr(torch, dtype))
        if wrong:
            raise RepoFormatError(f"{path}: config.json says weights_dtype {dtype}, but {len(wrong)} tensors are "
                                  f"stored as {state[wrong[0]].dtype} ({listing(wrong)})")
    return state
