"""Per-joint 3x3 covariance from a 6-vector via its Cholesky factor, and soft detach.

Parametrisation (the uncertainty head predicts ``s (..., 6)`` per joint, paper Sec. 3.2 "Per-keypoint
uncertainty"): ``s = [d0, d1, d2, l10, l20, l21]`` with

    L = [[softplus(d0) + eps, 0,                  0                 ],
         [l10,                softplus(d1) + eps, 0                 ],
         [l20,                l21,                softplus(d2) + eps]],      Sigma = L L^T.

Softplus (not exp) keeps the diagonal positive without overflow for large raw values and with a
gradient that never explodes; ``eps`` (default 1e-4 m, i.e. a 0.1 mm standard deviation floor) keeps
Sigma positive definite so ``log|Sigma|`` and the triangular solve stay finite. Units: L is in metres
(Sigma in m^2) when positions are in metres. ``L`` is one gather of ``[diag, off-diagonals, 0]`` by a fixed
index + ``reshape`` (no in-place index writes, and a handful of ops instead of nine selects and a stack), so it
is autograd- and ONNX-friendly and cheap for the per-frame uncertainty head.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

Tensor = torch.Tensor

#: Default floor added to the softplus diagonal of L (metres).
DEFAULT_CHOLESKY_EPS = 1e-4


def cholesky_from_params(s: Tensor, eps: float = DEFAULT_CHOLESKY_EPS) -> Tensor:
    """Lower-triangular ``L (..., 3, 3)`` with diagonal ``softplus(s[..., :3]) + eps`` from ``s (..., 6)``."""
    if s.shape[-1] != 6:
        raise ValueError(f"cholesky params must end in 6, got {tuple(s.shape)}")
    if eps < 0:
        raise ValueError(f"eps must be >= 0, got {eps}")
    diag = F.softplus(s[..., :3]) + eps
    # values = [d0, d1, d2, l10, l20, l21, 0]; row-major L picks them by _LOWER_INDEX.
    values = torch.cat((diag, s[..., 3:], torch.zeros_like(s[..., :1])), dim=-1)
    entries = values.index_select(-1, _lower_index(s.device))
    return entries.reshape(entries.shape[:-1] + (3, 3))  # shape from the result: keeps a traced batch dynamic


#: Row-major positions of L's 9 entries in ``[d0, d1, d2, l10, l20, l21, 0]``.
_LOWER_INDEX = (0, 6, 6, 3, 1, 6, 4, 5, 2)
_INDEX_CACHE: dict = {}


def _lower_index(device) -> Tensor:
    index = _INDEX_CACHE.get(device)
    if index is None:
        with torch.inference_mode(False):  # usable by autograd later even if first made in inference mode
            index = _INDEX_CACHE[device] = torch.tensor(_LOWER_INDEX, device=device)
    return index


def params_from_cholesky(chol: Tensor, eps: float = DEFAULT_CHOLESKY_EPS) -> Tensor:
    """Inverse of :func:`cholesky_from_params`: ``L (..., 3, 3)`` (diagonal > eps) -> ``s (..., 6)``."""
    if chol.shape[-2:] != (3, 3):
        raise ValueError(f"chol must end in (3, 3), got {tuple(chol.shape)}")
    y = torch.diagonal(chol, dim1=-2, dim2=-1) - eps
    if bool((y <= 0).any()):
        raise ValueError("params_from_cholesky needs every diagonal entry of L to exceed eps")
    raw_diag = y + torch.log(-torch.expm1(-y))  # softplus^-1(y) = log(expm1(y)), overflow-safe form
    off = torch.stack((chol[..., 1, 0], chol[..., 2, 0], chol[..., 2, 1]), dim=-1)
    return torch.cat((raw_diag, off), dim=-1)


def covariance_from_cholesky(chol: Tensor) -> Tensor:
    """``Sigma = L L^T``, ``(..., 3, 3) -> (..., 3, 3)`` (symmetric positive (semi-)definite)."""
    if chol.shape[-2:] != (3, 3):
        raise ValueError(f"chol must end in (3, 3), got {tuple(chol.shape)}")
    return chol @ chol.transpose(-1, -2)


def soft_detach(x: Tensor, alpha: float) -> Tensor:
    """``alpha * x.detach() + (1 - alpha) * x``: same value as ``x``, gradient scaled by ``1 - alpha``.

    ``alpha = 1`` is a full detach, ``alpha = 0`` the identity. EPFv2 starts with the uncertainty head
    detached from the trunk and lowers ``alpha`` over training (``losses.schedules.soft_detach_schedule``).
    """
    alpha = float(alpha)
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"soft detach alpha must be in [0, 1], got {alpha}")
    if alpha == 0.0:
        return x
    if alpha == 1.0:
        return x.detach()
    return alpha * x.detach() + (1.0 - alpha) * x
