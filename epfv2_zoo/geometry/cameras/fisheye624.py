"""Meta's FISHEYE624 camera model (projectaria-tools ``FisheyeRadTanThinPrism<6, true, true>``), with fx and fy.

Parameters ``(fx, fy, cx, cy, k0..k5, p0, p1, s0..s3)`` (16). For a camera-frame point ``(X, Y, Z)`` (OpenCV axes,
any unit), ``r = sqrt(X^2 + Y^2)`` and ``theta = atan2(r, Z)`` (the angle to the optical axis):

    theta_d = theta (1 + k0 theta^2 + k1 theta^4 + ... + k5 theta^12)            6 radial terms (Kannala-Brandt)
    q = theta_d (X, Y) / r,  rho^2 = |q|^2                                       distorted normalised point
    d_x = q_x + 2 (p0 q_x + p1 q_y) q_x + p0 rho^2 + s0 rho^2 + s1 rho^4           2 tangential, 4 thin-prism terms
    d_y = q_y + 2 (p0 q_x + p1 q_y) q_y + p1 rho^2 + s2 rho^2 + s3 rho^4
    u = fx d_x + cx,  v = fy d_y + cy                                            (pixel centres at integers)

Aria's own calibrations use one focal length ``f`` (15 parameters ``f, cu, cv, k0..k5, p0, p1, s0..s3``):
:func:`fisheye624_from_aria` / :func:`fisheye624_to_aria` convert (``fx = fy = f``). Aria's tangential pair is
OpenCV's ``(p2, p1)`` in this order (``p0`` multiplies ``rho^2 + 2 q_x^2``).

Validity: ``theta`` below the first angle where ``theta_d`` stops increasing (capped at pi, as
:mod:`~epfv2_zoo.geometry.cameras.kannala_brandt`, so fields of view past 180 degrees work), and the tangential /
thin-prism map locally invertible there (its 2x2 Jacobian determinant > 0): past a fold two rays share a pixel.
Invalid points get the principal point with zero gradient.

Unprojection inverts the two stages in turn, both iteratively, both with their convergence checked: 2D Newton on
``d(q) = (pixel - c) / f`` (:func:`~epfv2_zoo.geometry.cameras.newton.newton_step_2d`, iterates kept inside the
radial domain), then Kannala-Brandt's 1D Newton on ``theta_d`` (:func:`~epfv2_zoo.geometry.cameras.kannala_brandt.
kb_rays`). Each stage runs without autograd and ends with one differentiable Newton step, which gives the
implicit-function gradient of the converged solution. A pixel whose Newton iteration does not reproduce it to
100 ulp is invalid (ray: the optical axis).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import torch

from epfv2_zoo.geometry.cameras.base import Tensor, check_param_shape, register_camera_model
from epfv2_zoo.geometry.cameras.intrinsics import from_pixels, to_pixels
from epfv2_zoo.geometry.cameras.kannala_brandt import ThetaPolynomialModel, kb_plane, kb_rays
from epfv2_zoo.geometry.cameras.newton import converged_2d, newton_step_2d
from epfv2_zoo.geometry.cameras.radial import odd_poly

#: Newton steps used to undo the tangential / thin-prism map (run without autograd; 4-6 suffice for real lenses).
NEWTON_STEPS = 12


def _distort(p: Tensor, q: Tensor, jacobian: bool = True) -> tuple[Tensor, Tensor | None]:
    """Tangential + thin-prism map of ``q (..., N, 2)`` and its Jacobian ``(..., N, 2, 2)`` (None if not asked).

    ``p`` is ``params.unsqueeze(-2)``: ``p[..., k]`` broadcasts with ``(..., N)``.
    """
    p0, p1, s0, s1, s2, s3 = (p[..., i] for i in range(10, 16))
    x, y = q[..., 0], q[..., 1]
    rho2 = x * x + y * y
    t = 2.0 * (p0 * x + p1 * y)
    prism_x = rho2 * (s0 + s1 * rho2)
    prism_y = rho2 * (s2 + s3 * rho2)
    value = torch.stack([x * (1.0 + t) + p0 * rho2 + prism_x, y * (1.0 + t) + p1 * rho2 + prism_y], -1)
    if not jacobian:
        return value, None
    gx = 2.0 * (s0 + 2.0 * s1 * rho2)  # d prism_x / d rho2, times 2 (d rho2 / dx = 2x)
    gy = 2.0 * (s2 + 2.0 * s3 * rho2)
    jxx = 1.0 + 6.0 * p0 * x + 2.0 * p1 * y + gx * x
    jxy = 2.0 * (p1 * x + p0 * y) + gx * y
    jyx = 2.0 * (p0 * y + p1 * x) + gy * x
    jyy = 1.0 + 2.0 * p0 * x + 6.0 * p1 * y + gy * y
    jac = torch.stack([torch.stack([jxx, jxy], -1), torch.stack([jyx, jyy], -1)], -2)
    return value, jac


def _det(jac: Tensor) -> Tensor:
    return jac[..., 0, 0] * jac[..., 1, 1] - jac[..., 0, 1] * jac[..., 1, 0]


@register_camera_model
class Fisheye624(ThetaPolynomialModel):
    """FISHEYE624 (module docstring); validate / resize / shift: :class:`FocalCentreModel` (exact: every non-affine
    term acts on the normalised plane); the valid field: :class:`ThetaPolynomialModel`."""

    name: ClassVar[str] = "fisheye624"
    param_names: ClassVar[tuple[str, ...]] = (
        ("fx", "fy", "cx", "cy") + tuple(f"k{i}" for i in range(6)) + ("p0", "p1") + tuple(f"s{i}" for i in range(4)))
    radial: ClassVar[slice] = slice(4, 10)

    @classmethod
    def project(cls, params: Tensor, points_cam: Tensor, domain: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Camera-frame points ``(..., N, 3)`` (m) to pixels ``(..., N, 2)`` and validity ``(..., N)``;
        ``domain`` = :meth:`domain` of ``params`` when already known."""
        p = params.unsqueeze(-2)
        q, valid = kb_plane(p[..., cls.radial], points_cam, cls.max_angle(params) if domain is None else domain)
        d, jac = _distort(p, q)
        valid = valid & (_det(jac) > 0)
        d = torch.where(valid.unsqueeze(-1), d, torch.zeros_like(d))
        return to_pixels(params, d), valid

    @classmethod
    def unproject(cls, params: Tensor, pixels: Tensor) -> tuple[Tensor, Tensor]:
        """Pixels ``(..., N, 2)`` to unit camera-frame rays ``(..., N, 3)`` and validity ``(..., N)``."""
        p = params.unsqueeze(-2)
        target = from_pixels(params, pixels)
        theta_max = cls.max_angle(params)
        rho_max = odd_poly(theta_max, params[..., cls.radial]).unsqueeze(-1).unsqueeze(-1)  # |q| at theta_max
        with torch.no_grad():
            p0, t0 = p.detach(), target.detach()
            q = t0.clone()
            for _ in range(NEWTON_STEPS):
                q = newton_step_2d(lambda x: _distort(p0, x), q, t0)
                # Keep iterates inside the radial domain (outside it the polynomial terms can run off).
                norm = q.norm(dim=-1, keepdim=True)
                q = torch.where(norm > rho_max, q * (rho_max / norm.clamp_min(1e-30)), q)
            value, jac = _distort(p0, q)
            valid = converged_2d(value, t0) & (_det(jac) > 0) & torch.isfinite(q).all(-1)
            q = torch.where(valid.unsqueeze(-1), q, torch.zeros_like(q))
        q = newton_step_2d(lambda x: _distort(p, x), q, torch.where(valid.unsqueeze(-1), target, torch.zeros_like(q)))
        rays, radial_ok = kb_rays(p[..., cls.radial], q, theta_max)
        valid = valid & radial_ok
        axis = torch.zeros_like(rays)
        axis[..., 2] = 1.0
        return torch.where(valid.unsqueeze(-1), rays, axis), valid


def fisheye624_from_aria(values: Sequence[float] | Tensor, dtype: torch.dtype = torch.float64) -> Tensor:
    """Our ``(16,)`` parameters from projectaria-tools' 15 ``(f, cu, cv, k0..k5, p0, p1, s0..s3)`` (``fx = fy = f``).

    Both use pixel centres at integer coordinates, so ``cu, cv`` carry over unchanged.
    """
    v = torch.as_tensor(values, dtype=dtype).flatten()
    if v.numel() != 15:
        raise ValueError(f"an Aria FISHEYE624 calibration has 15 parameters (f, cu, cv, k0..k5, p0, p1, s0..s3), "
                         f"got {v.numel()}")
    params = torch.cat([v[:1], v[:1], v[1:]])
    Fisheye624.validate_params(params)
    return params


def fisheye624_to_aria(params: Tensor, rtol: float = 1e-9) -> list[float]:
    """projectaria-tools' 15 parameters of ``params (16,)``; ``ValueError`` unless ``fx == fy`` (within ``rtol``)."""
    check_param_shape(Fisheye624, params)
    p = params.detach().double().flatten().tolist()
    if abs(p[0] - p[1]) > rtol * abs(p[0]):
        raise ValueError(f"Aria's FISHEYE624 has one focal length; this camera has fx = {p[0]:g}, fy = {p[1]:g}")
    return [p[0]] + p[2:]


__all__ = ["Fisheye624", "fisheye624_from_aria", "fisheye624_to_aria"]
