"""A guarded Newton step for 2D maps of the image plane, shared by the models that invert a 2D distortion.

Pinhole (OpenCV radial-tangential) and FISHEYE624 (tangential and thin-prism terms) both unproject by solving
``distort(q) = target`` for ``q (..., N, 2)`` with a handful of Newton steps; this is the one step they share.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

Tensor = torch.Tensor


def newton_step_2d(distort: Callable[[Tensor], tuple[Tensor, Tensor]], q: Tensor, target: Tensor) -> Tensor:
    """One Newton step on ``distort(q) = target`` (all ``(..., N, 2)``); ``distort`` returns the value ``(..., N, 2)``
    and its Jacobian ``(..., N, 2, 2)`` (``jac[..., i, j] = d value_i / d q_j``).

    The 2x2 solve is closed form with the determinant kept away from zero (a singular Jacobian gives a large, finite
    step rather than inf / NaN; the caller's convergence test then marks the point invalid).
    """
    value, jac = distort(q)
    res = value - target
    a, b, c, d = jac[..., 0, 0], jac[..., 0, 1], jac[..., 1, 0], jac[..., 1, 1]
    det = a * d - b * c
    tiny = torch.finfo(q.dtype).tiny ** 0.5
    det = torch.where(det.abs() < tiny, torch.full_like(det, tiny), det)
    dx = (d * res[..., 0] - b * res[..., 1]) / det
    dy = (a * res[..., 1] - c * res[..., 0]) / det
    return q - torch.stack([dx, dy], -1)


def converged_2d(value: Tensor, target: Tensor) -> Tensor:
    """``(..., N)`` bool: ``value`` reproduces ``target`` (``(..., N, 2)``) to 100 ulp of its size, and is finite."""
    eps = torch.finfo(value.dtype).eps
    ok = (value - target).norm(dim=-1) <= 100.0 * eps * (1.0 + target.norm(dim=-1))
    return ok & torch.isfinite(value).all(-1)
