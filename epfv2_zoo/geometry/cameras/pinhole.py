"""Pinhole camera with OpenCV radial-tangential distortion (``cv2.projectPoints`` with 5 coefficients).

Parameters ``(fx, fy, cx, cy, k1, k2, p1, p2, k3)``; all distortion zeros is the ideal pinhole. With
``(x, y) = (X / Z, Y / Z)`` and ``r^2 = x^2 + y^2`` (camera frame, OpenCV axes, metres):

    x' = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y' = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
    u = fx x' + cx,  v = fy y' + cy      (pixel centres at integers)

Validity: ``Z > Z_EPS * max(|X|, |Y|, |Z|)`` (in front; the test is on the direction, like everything
else in a central projection, so metres or millimetres give the same mask) and ``r < r_max`` where ``r_max`` is the first radius at which the radial map
``r (1 + k1 r^2 + ...)`` stops increasing (there the image folds back and a far-off-axis point lands
inside the image), capped at ``tan(89.9 deg)``. Invalid points get the principal point ``(cx, cy)`` as a
finite placeholder, with zero gradient. Unprojection inverts the distortion with a fixed number of 2D
Newton steps run without autograd, then one differentiable Newton step, which gives the implicit-function
gradient of the converged solution; rays are unit vectors; a pixel is valid when that solution lies in
the monotonic domain and reproduces the pixel.
"""

from __future__ import annotations

import math
from typing import ClassVar

import torch

from epfv2_zoo.geometry.cameras.base import Tensor, register_camera_model
from epfv2_zoo.geometry.cameras.intrinsics import FocalCentreModel, from_pixels, rescale_points, to_pixels
from epfv2_zoo.geometry.cameras.newton import converged_2d, newton_step_2d
from epfv2_zoo.geometry.cameras.radial import PINHOLE_MAX_ANGLE, monotonic_limit

#: Points with ``Z <= Z_EPS * max(|X|, |Y|, |Z|)`` (at or behind the camera plane) are invalid.
Z_EPS = 1e-6
#: Newton steps used to invert the distortion (run without autograd).
NEWTON_STEPS = 20


def _radial_coeffs(params: Tensor) -> Tensor:
    """``(k1, k2, k3)`` from ``params (..., 9)``: ``(..., 3)``."""
    return params[..., [4, 5, 8]]


def _distort(p: Tensor, xy: Tensor, jacobian: bool = True) -> tuple[Tensor, Tensor | None]:
    """Distorted ``(x', y')`` ``(..., N, 2)`` and the 2x2 Jacobian ``(..., N, 2, 2)`` of the map at ``xy`` (None
    with ``jacobian=False``: projection needs only the value).

    ``p`` is ``params.unsqueeze(-2)`` so that ``p[..., k]`` broadcasts with ``(..., N)``.
    """
    if not jacobian:
        # The same polynomial on (x, y) as one vector (about half the ops; projection runs every frame):
        # tangential (x, y) terms = 2xy (p1, p2) + (r^2 + 2x^2, r^2 + 2y^2) (p2, p1).
        sq = xy * xy
        r2 = sq.sum(-1, keepdim=True)
        k = p[..., 4:6]  # (..., 1, 2): broadcasts with (..., N, 2) / (..., N, 1)
        radial = 1.0 + r2 * (k[..., :1] + r2 * (k[..., 1:] + r2 * p[..., 8:9]))
        tangential = p[..., 6:8]
        two_xy = 2.0 * xy.prod(-1, keepdim=True)
        return xy * radial + two_xy * tangential + (r2 + 2.0 * sq) * tangential.flip(-1), None
    k1, k2, p1, p2, k3 = p[..., 4], p[..., 5], p[..., 6], p[..., 7], p[..., 8]
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
    cross = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    jxx = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
    jyy = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
    jac = torch.stack([torch.stack([jxx, cross], -1), torch.stack([cross, jyy], -1)], -2)
    return torch.stack([xd, yd], -1), jac


def _newton_step(p: Tensor, xy: Tensor, target: Tensor) -> Tensor:
    """One Newton step on ``distort(xy) = target`` (``(..., N, 2)``), with a guarded 2x2 solve."""
    return newton_step_2d(lambda q: _distort(p, q), xy, target)


@register_camera_model
class Pinhole(FocalCentreModel):
    """Pinhole + OpenCV radial-tangential distortion (module docstring); validate/resize/shift: FocalCentreModel."""

    name: ClassVar[str] = "pinhole"
    param_names: ClassVar[tuple[str, ...]] = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")

    @classmethod
    def max_radius(cls, params: Tensor) -> Tensor:
        """``(...)`` the normalised radius ``r = |(X, Y)| / Z`` where the radial map stops increasing."""
        return monotonic_limit(_radial_coeffs(params), PINHOLE_MAX_ANGLE, torch.tan)

    @classmethod
    def domain(cls, params: Tensor) -> Tensor:
        """:meth:`max_radius` (``project``'s validity radius, see ``CameraModel.domain``)."""
        return cls.max_radius(params)

    @classmethod
    def widest_domain(cls, params: Tensor) -> Tensor:
        """``(...)`` ``tan(89.9 deg)``, the search cap of :meth:`max_radius` (see ``CameraModel.widest_domain``)."""
        return torch.full(params.shape[:-1], math.tan(PINHOLE_MAX_ANGLE), dtype=params.dtype, device=params.device)

    @classmethod
    def project(cls, params: Tensor, points_cam: Tensor, domain: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Camera-frame points ``(..., N, 3)`` (m) to pixels ``(..., N, 2)`` and validity ``(..., N)``;
        ``domain`` = :meth:`domain` of ``params`` when already known."""
        points_cam = rescale_points(points_cam)
        z = points_cam[..., 2]
        in_front = z > Z_EPS
        z_safe = torch.where(in_front, z, torch.ones_like(z))
        xy = points_cam[..., :2] / z_safe.unsqueeze(-1)
        r_max = (cls.max_radius(params) if domain is None else domain).unsqueeze(-1)
        valid = in_front & ((xy * xy).sum(-1) < r_max * r_max)
        xy = torch.where(valid.unsqueeze(-1), xy, torch.zeros_like(xy))
        distorted, _ = _distort(params.unsqueeze(-2), xy, jacobian=False)
        return to_pixels(params, distorted), valid

    @classmethod
    def unproject(cls, params: Tensor, pixels: Tensor) -> tuple[Tensor, Tensor]:
        """Pixels ``(..., N, 2)`` to unit camera-frame rays ``(..., N, 3)`` and validity ``(..., N)``."""
        target = from_pixels(params, pixels)
        p = params.unsqueeze(-2)
        r_max = cls.max_radius(params).unsqueeze(-1).unsqueeze(-1)
        with torch.no_grad():
            p0, t0 = p.detach(), target.detach()
            xy = t0.clone()
            for _ in range(NEWTON_STEPS):
                xy = _newton_step(p0, xy, t0)
                # Keep iterates inside the monotonic domain (outside it Newton can run off to infinity).
                norm = xy.norm(dim=-1, keepdim=True)
                xy = torch.where(norm > r_max, xy * (r_max / norm.clamp_min(1e-30)), xy)
            value, _ = _distort(p0, xy, jacobian=False)
            valid = converged_2d(value, t0) & (xy.norm(dim=-1) < r_max.squeeze(-1)) & torch.isfinite(xy).all(-1)
            xy = torch.where(valid.unsqueeze(-1), xy, torch.zeros_like(xy))
        xy = _newton_step(p, xy, torch.where(valid.unsqueeze(-1), target, torch.zeros_like(target)))
        rays = torch.cat([xy, torch.ones_like(xy[..., :1])], dim=-1)
        return rays / rays.norm(dim=-1, keepdim=True), valid


__all__ = ["Pinhole"]
