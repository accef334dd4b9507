"""Starting points of a camera fit (:mod:`epfv2_zoo.geometry.calibration`): a grid of intrinsics, each with its pose in
closed form, ranked by median reprojection error.

Frames: ``points (N, 3)`` headset frame (m); poses are ``camera_from_headset`` as ``rot (G, 3, 3)``, ``t (G, 3)`` (m);
pixels ``(N, 2)`` with pixel centres at integers. All float64.
"""

from __future__ import annotations

import itertools

import torch

from epfv2_zoo.geometry.cameras import CameraModel

Tensor = torch.Tensor
F64 = torch.float64
#: Reprojection error (px) standing in for a point that the estimate puts outside the model's domain.
INVALID_ERROR_PX = 1e4


def initial_intrinsics(cls: type[CameraModel], width: int, height: int, focal_grid: tuple[float, ...],
                       shape_grid: tuple[tuple[str, tuple[float, ...]], ...]) -> tuple[Tensor, Tensor]:
    """Candidate parameters ``(G, P)`` and the index ``(G,)`` of each one's shape setting.

    Principal point at the image centre, ``fx = fy = focal * max(width, height)`` for each ``focal`` of
    ``focal_grid``, the shape parameters named in ``shape_grid`` over their grids, every other parameter 0.
    """
    names = cls.param_names
    grid = {n: vals for n, vals in shape_grid if n in names}
    shape_names = list(grid)
    shape_values = list(itertools.product(*(grid[n] for n in shape_names))) or [()]
    size = max(width, height)
    rows, groups = [], []
    for g, values in enumerate(shape_values):
        for f in focal_grid:
            p = dict.fromkeys(names, 0.0)
            p.update(fx=f * size, fy=f * size, cx=(width - 1) / 2, cy=(height - 1) / 2)
            p.update(zip(shape_names, values))
            rows.append([p[n] for n in names])
            groups.append(g)
    return torch.tensor(rows, dtype=F64), torch.tensor(groups)


def kabsch(src: Tensor, dst: Tensor, w: Tensor) -> tuple[Tensor, Tensor]:
    """Weighted rigid fit ``dst ~ R src + t``: ``src (N, 3)``, ``dst (G, N, 3)``, ``w (G, N)`` -> ``(G,3,3), (G,3)``."""
    wn = w / w.sum(-1, keepdim=True).clamp_min(1e-12)
    cs = torch.einsum("gn,nc->gc", wn, src)
    cd = torch.einsum("gn,gnc->gc", wn, dst)
    h = torch.einsum("gn,gna,gnb->gab", wn, src.unsqueeze(0) - cs.unsqueeze(1), dst - cd.unsqueeze(1))
    u, _, vt = torch.linalg.svd(h)
    d = torch.sign(torch.linalg.det(vt.transpose(-1, -2) @ u.transpose(-1, -2)))
    d = torch.where(d == 0, torch.ones_like(d), d)
    diag = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), d], -1))
    rot = vt.transpose(-1, -2) @ diag @ u.transpose(-1, -2)
    return rot, cd - (rot @ cs.unsqueeze(-1)).squeeze(-1)


def ray_dlt(points: Tensor, rays: Tensor, w: Tensor) -> tuple[Tensor, Tensor]:
    """Pose from rays: minimise ``sum w |ray x (M [p; 1])|^2`` over ``M (3, 4)``, then project to ``[R | t]``.

    ``points (N, 3)``, unit ``rays (G, N, 3)``, ``w (G, N)``. Uses ``A_i^T A_i = (I - r r^T) kron (p p^T)``.
    """
    mean = points.mean(0)
    scale = (points - mean).norm(dim=-1).mean().clamp_min(1e-9)
    ph = torch.cat([(points - mean) / scale, torch.ones_like(points[:, :1])], -1)  # (N, 4)
    eye = torch.eye(3, dtype=rays.dtype)
    proj = eye - rays.unsqueeze(-1) * rays.unsqueeze(-2)  # (G, N, 3, 3)
    normal = torch.einsum("gn,gnab,ncd->gacbd", w, proj, ph.unsqueeze(-1) * ph.unsqueeze(-2)).reshape(-1, 12, 12)
    m = torch.linalg.eigh(normal)[1][..., 0].reshape(-1, 3, 4)
    u, s, vt = torch.linalg.svd(m[..., :3])
    sign = torch.sign(torch.linalg.det(m[..., :3]))
    sign = torch.where(sign == 0, torch.ones_like(sign), sign)
    m = m * sign[:, None, None]  # the eigenvector's sign is arbitrary: pick det(R) = +1
    rot = sign[:, None, None] * (u @ vt)
    k = s.mean(-1) / scale
    t = m[..., 3] / k[:, None] - (rot @ mean)
    return rot, t


def pixel_errors(cls: type[CameraModel], params: Tensor, rot: Tensor, t: Tensor, points: Tensor, pixels: Tensor,
                 depth_known: bool, widest: bool = False) -> tuple[Tensor, Tensor]:
    """Reprojection errors ``(..., N)`` px and whether the model projects each point ``(..., N)`` bool.

    Points the model cannot project (outside its domain, or, without depths, behind the camera) get
    ``INVALID_ERROR_PX``. ``widest=True`` projects with :meth:`CameraModel.widest_domain` (the fit's objective: the
    model's formula past a fold); False with the model's own domain (what a rig does, and what reports use).
    """
    cam = points @ rot.transpose(-1, -2) + t.unsqueeze(-2)
    domain = cls.widest_domain(params) if widest else None
    uv, valid = cls.project(params, cam) if domain is None else cls.project(params, cam, domain=domain)
    if not depth_known:
        valid = valid & (cam[..., 2] > 0)
    err = (uv - pixels).norm(dim=-1)
    return torch.where(valid, err, torch.full_like(err, INVALID_ERROR_PX)), valid


def initial_poses(cls: type[CameraModel], params: Tensor, points: Tensor, pixels: Tensor,
                  depths: Tensor | None) -> tuple[Tensor, Tensor, Tensor]:
    """Closed-form poses ``(G,3,3), (G,3)`` for candidate ``params (G, P)`` and their median errors ``(G,)``.

    With ``depths (N,)`` (m): the rays scaled to their depths, Kabsch against the points; without: a DLT on the rays.
    Both are re-solved twice on the points whose residual is below 3x the median (gross outliers out).
    """
    g = params.shape[0]
    rays, ok = cls.unproject(params, pixels.expand(g, -1, -1))
    if depths is not None:
        ok = ok & (rays[..., 2] > 0.05)
        cam = rays / rays[..., 2:3].clamp_min(0.05) * depths.unsqueeze(-1)
    w = ok.to(F64)
    for _ in range(3):
        if depths is not None:
            rot, t = kabsch(points, cam, w)
            res = (points @ rot.transpose(-1, -2) + t.unsqueeze(-2) - cam).norm(dim=-1)
        else:
            rot, t = ray_dlt(points, rays, w)
            c = points @ rot.transpose(-1, -2) + t.unsqueeze(-2)
            res = torch.linalg.cross(c / c.norm(dim=-1, keepdim=True).clamp_min(1e-12), rays, dim=-1).norm(dim=-1)
        med = torch.where(ok, res, torch.full_like(res, float("inf"))).nanmedian(dim=-1).values
        w = (ok & (res <= 3 * med.unsqueeze(-1))).to(F64)
    err, _ = pixel_errors(cls, params, rot, t, points, pixels, depths is not None, widest=True)
    return rot, t, err.median(dim=-1).values
