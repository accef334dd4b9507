"""Kannala-Brandt fisheye camera, as OpenCV's ``cv2.fisheye`` model (equidistant + 4 odd coefficients).

Parameters ``(fx, fy, cx, cy, k1, k2, k3, k4)``. For a camera-frame point ``(X, Y, Z)`` (OpenCV axes, m),
``r = sqrt(X^2 + Y^2)`` and ``theta = atan2(r, Z)`` (the angle to the optical axis, in ``[0, pi]``):

    theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)
    u = fx theta_d X / r + cx,  v = fy theta_d Y / r + cy      (pixel centres at integers)

Validity (a decision; OpenCV itself only handles ``Z > 0``): a point is valid when ``theta < theta_max``,
where ``theta_max`` is the first angle at which ``theta_d`` stops increasing, capped at ``pi``. So a point
behind the camera plane (``theta > pi / 2``) *is* valid when the polynomial stays monotonic up to its
angle: fisheye lenses with more than 180 degrees of field exist, and the image-bounds test (done by the
rig) rejects the rest. Invalid are: the camera centre, a thin cone around the backward axis
(``r <= 1e-4 |Z|`` with ``Z <= 0``), and angles past ``theta_max``. Invalid points get the principal
point ``(cx, cy)`` as a finite placeholder, with zero gradient.

Near the optical axis (``r^2 <= 1e-8 Z^2``) ``theta_d / r`` is evaluated by its Taylor series
``(1 + (k1 - 1/3) r^2 / Z^2) / Z``, exact to float64 rounding there, so the value and the gradient stay
finite (no NaN from ``sqrt`` or ``0 / 0`` at ``r = 0``). Unprojection solves ``theta_d(theta) = |m|`` by
Newton steps without autograd, then one differentiable Newton step (implicit-function gradient).
"""

from __future__ import annotations

import math
from typing import ClassVar

import torch

from epfv2_zoo.geometry.cameras.base import Tensor, register_camera_model
from epfv2_zoo.geometry.cameras.intrinsics import FocalCentreModel, from_pixels, rescale_points, to_pixels
from epfv2_zoo.geometry.cameras.radial import monotonic_limit, odd_poly, odd_poly_derivative

#: Below this ``(r / Z)^2`` (projection) or ``theta_d^2`` (unprojection), Taylor series replace the ratios.
AXIS_T2 = 1e-8
#: Newton steps used to invert ``theta_d(theta)`` (run without autograd).
NEWTON_STEPS = 20


def kb_plane(k: Tensor, points_cam: Tensor, theta_max: Tensor) -> tuple[Tensor, Tensor]:
    """Kannala-Brandt's distorted image-plane point ``m = theta_d (X, Y) / r`` ``(..., N, 2)``, validity ``(..., N)``.

    ``k (..., 1, K)``: the odd theta polynomial's coefficients with the point axis inserted (any ``K``: 4 for OpenCV
    fisheye, 6 for FISHEYE624); ``points_cam (..., N, 3)`` camera frame (any unit); ``theta_max (...)`` the valid
    angle (rad, :func:`~epfv2_zoo.geometry.cameras.radial.monotonic_limit`). Invalid points get ``m = 0``.
    """
    points_cam = rescale_points(points_cam)
    x, y, z = points_cam[..., 0], points_cam[..., 1], points_cam[..., 2]
    r2 = x * x + y * y
    near = r2 <= AXIS_T2 * z * z  # includes the camera centre (0 <= 0)
    front = z > 0
    r = torch.sqrt(torch.where(near, torch.ones_like(r2), r2))
    theta = torch.atan2(r, z)
    scale_far = odd_poly(theta, k) / r
    z_safe = torch.where(near & front, z, torch.ones_like(z))
    scale_near = (1.0 + (k[..., 0] - 1.0 / 3.0) * r2 / (z_safe * z_safe)) / z_safe
    scale = torch.where(near, scale_near, scale_far)
    theta = torch.where(near, torch.where(front, torch.zeros_like(z), torch.full_like(z, math.pi)), theta)
    valid = (theta < theta_max.unsqueeze(-1)) & (front | ~near)
    xy = points_cam[..., :2]
    m = torch.where(valid.unsqueeze(-1), xy * scale.unsqueeze(-1), torch.zeros_like(xy))
    return m, valid


def kb_rays(k: Tensor, m: Tensor, theta_max: Tensor) -> tuple[Tensor, Tensor]:
    """Unit camera-frame rays ``(..., N, 3)`` and validity ``(..., N)`` of distorted image-plane points
    ``m (..., N, 2)`` (the inverse of :func:`kb_plane`).

    Same ``k (..., 1, K)`` and ``theta_max (...)`` as :func:`kb_plane`. Safeguarded Newton (bisection where a
    step leaves the bracket) on ``theta_d(theta) = |m|`` without autograd, its convergence checked (100 ulp), then one
    differentiable Newton step (implicit-function gradient). Points past ``theta_d(theta_max)``, or where Newton did not
    converge, get the optical axis.
    """
    td2 = (m * m).sum(-1)
    near = td2 < AXIS_T2
    theta_d = torch.sqrt(torch.where(near, torch.ones_like(td2), td2))
    theta_max = theta_max.unsqueeze(-1)
    with torch.no_grad():
        k0, target = k.detach(), theta_d.detach()
        # Safeguarded Newton: theta_d increases on [0, theta_max], so the root stays bracketed by [lo, hi]; a step
        # that leaves the bracket (near theta_max the derivative goes to 0) bisects instead.
        lo, hi = torch.zeros_like(target), theta_max.expand_as(target)
        theta = torch.minimum(target, theta_max)
        for _ in range(NEWTON_STEPS):
            f = odd_poly(theta, k0) - target
            lo, hi = torch.where(f <= 0, theta, lo), torch.where(f > 0, theta, hi)
            step = theta - f / odd_poly_derivative(theta, k0).clamp_min(1e-12)
            theta = torch.where((step >= lo) & (step <= hi), step, 0.5 * (lo + hi))
        eps = torch.finfo(theta.dtype).eps
        converged = (odd_poly(theta, k0) - target).abs() <= 100.0 * eps * (1.0 + target)
        valid = near | (converged & (theta < theta_max))
        solved = valid & ~near
        theta = torch.where(solved, theta, torch.zeros_like(theta))  # placeholder: f(0) = 0, f'(0) = 1
    # One differentiable Newton step from the converged angle: the implicit-function gradient.
    target_d = torch.where(solved, theta_d, torch.zeros_like(theta_d))
    theta = theta - (odd_poly(theta, k) - target_d) / odd_poly_derivative(theta, k)
    s_far = torch.sin(theta) / theta_d
    s_near = 1.0 - (k[..., 0] + 1.0 / 6.0) * td2
    s = torch.where(near, s_near, s_far)
    cos = torch.where(near, 1.0 - 0.5 * td2, torch.cos(theta))
    rays = torch.cat([m * s.unsqueeze(-1), cos.unsqueeze(-1)], dim=-1)
    axis = torch.zeros_like(rays)
    axis[..., 2] = 1.0
    rays = torch.where(valid.unsqueeze(-1), rays, axis)
    return rays / rays.norm(dim=-1, keepdim=True), valid


class ThetaPolynomialModel(FocalCentreModel):
    """Base of the models built on Kannala-Brandt's odd theta polynomial (its coefficients at ``params[..., radial]``):
    the valid field is where that polynomial increases. Validate / resize / shift: :class:`FocalCentreModel`."""

    #: Where the theta polynomial's coefficients sit in the parameter vector.
    radial: ClassVar[slice]

    @classmethod
    def max_angle(cls, params: Tensor) -> Tensor:
        """``(...)`` the angle to the axis (rad, at most pi) up to which ``theta_d`` increases."""
        return monotonic_limit(params[..., cls.radial], math.pi)

    @classmethod
    def domain(cls, params: Tensor) -> Tensor:
        """:meth:`max_angle` (``project``'s validity angle, see ``CameraModel.domain``)."""
        return cls.max_angle(params)

    @classmethod
    def widest_domain(cls, params: Tensor) -> Tensor:
        """``(...)`` pi: every direction off the backward axis (see ``CameraModel.widest_domain``)."""
        return torch.full(params.shape[:-1], math.pi, dtype=params.dtype, device=params.device)


@register_camera_model
class KannalaBrandt(ThetaPolynomialModel):
    """OpenCV fisheye, Kannala-Brandt with 4 coefficients (module docstring); the rest: ThetaPolynomialModel."""

    name: ClassVar[str] = "kannala_brandt"
    param_names: ClassVar[tuple[str, ...]] = ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")
    radial: ClassVar[slice] = slice(4, 8)

    @classmethod
    def project(cls, params: Tensor, points_cam: Tensor, domain: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Camera-frame points ``(..., N, 3)`` (m) to pixels ``(..., N, 2)`` and validity ``(..., N)``;
        ``domain`` = :meth:`domain` of ``params`` when already known."""
        theta_max = cls.max_angle(params) if domain is None else domain
        m, valid = kb_plane(params[..., cls.radial].unsqueeze(-2), points_cam, theta_max)
        return to_pixels(params, m), valid

    @classmethod
    def unproject(cls, params: Tensor, pixels: Tensor) -> tuple[Tensor, Tensor]:
        """Pixels ``(..., N, 2)`` to unit camera-frame rays ``(..., N, 3)`` and validity ``(..., N)``."""
        return kb_rays(params[..., cls.radial].unsqueeze(-2), from_pixels(params, pixels), cls.max_angle(params))


__all__ = ["KannalaBrandt", "ThetaPolynomialModel", "kb_plane", "kb_rays"]
