"""Whether several sequences were recorded with one rig, before their correspondences are pooled into one fit.

A camera-frame depth is linear in the headset-frame point: ``depth = a . p + b`` with ``a`` the camera's optical axis
in the headset frame (the third row of ``camera_from_headset``, a unit vector) and ``b`` its offset (m). Least squares
gives ``(a, b)`` per sequence without any intrinsics; if the sequences share the camera, one ``(a, b)`` explains them
all as well as each explains its own. :func:`check_shared_rig` compares the pooled RMS with the per-sequence ones and
raises a ``ValueError`` naming the sequence and camera that differ (by the angle between optical axes and the offset).

Points ``(N, 3)`` headset frame and depths ``(N,)`` camera frame, metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

Tensor = torch.Tensor
#: The pooled depth fit may exceed the worst per-sequence RMS by this factor plus SLACK_M before the rigs differ.
RMS_FACTOR = 3.0
SLACK_M = 1e-3
#: Fewest points of a sequence for its own plane (4 unknowns; a few more to be meaningful).
MIN_POINTS = 8


@dataclass(frozen=True)
class DepthPlane:
    """``depth = axis . p + offset`` fitted to one camera's points: ``axis (3,)``, ``offset`` m, ``rms_m`` m."""

    axis: Tensor
    offset: float
    rms_m: float


def depth_plane(points: Tensor, depths: Tensor) -> DepthPlane:
    """Least-squares ``depth = axis . p + offset`` over ``points (N, 3)``, ``depths (N,)`` (float64)."""
    a = torch.cat([points.double(), torch.ones_like(points[:, :1]).double()], dim=-1)
    sol = torch.linalg.lstsq(a, depths.double().unsqueeze(-1)).solution.squeeze(-1)
    plane = DepthPlane(axis=sol[:3], offset=float(sol[3]), rms_m=0.0)
    return DepthPlane(axis=plane.axis, offset=plane.offset, rms_m=_rms(plane, points, depths))


def check_shared_rig(camera: str, names: Sequence[str], points: Sequence[Tensor], depths: Sequence[Tensor]) -> None:
    """Raise ``ValueError`` unless one depth plane explains every sequence's points of ``camera`` (module docstring).

    ``names[i]`` labels sequence ``i``, whose points in front of the camera are ``points[i] (N_i, 3)`` with their
    ``depths[i] (N_i,)``. Sequences with fewer than ``MIN_POINTS`` points take part only in the pooled fit.
    """
    own = {n: depth_plane(p, d) for n, p, d in zip(names, points, depths) if p.shape[0] >= MIN_POINTS}
    if len(own) < 2:
        return
    pooled = depth_plane(torch.cat(list(points)), torch.cat(list(depths)))
    worst_own = max(plane.rms_m for plane in own.values())
    if pooled.rms_m <= RMS_FACTOR * worst_own + SLACK_M:
        return

    # The odd one out: the sequence the pooled plane explains worst, against the plane of all the others.
    by_name = {n: (p, d) for n, p, d in zip(names, points, depths)}
    odd = max(own, key=lambda n: _rms(pooled, *by_name[n]))
    rest = depth_plane(torch.cat([by_name[n][0] for n in names if n != odd]),
                       torch.cat([by_name[n][1] for n in names if n != odd]))
    cos = float(torch.dot(own[odd].axis, rest.axis) / (own[odd].axis.norm() * rest.axis.norm()).clamp_min(1e-12))
    angle = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
    offset_mm = abs(own[odd].offset - rest.offset) * 1000
    raise ValueError(
        f"{camera}: the sequences do not share one rig: {odd}'s optical axis (from its depth labels) is "
        f"{angle:.2f} deg from the other sequences' and its offset differs by {offset_mm:.1f} mm (one depth plane for "
        f"all: RMS {pooled.rms_m * 1000:.2f} mm; each sequence's own: at most {worst_own * 1000:.2f} mm); calibrate "
        "each rig separately")


def _rms(plane: DepthPlane, points: Tensor, depths: Tensor) -> float:
    """RMS (m) of ``plane``'s depth error over ``points (N, 3)``, ``depths (N,)``."""
    pred = points.double() @ plane.axis + plane.offset
    return float(((pred - depths.double()) ** 2).mean().sqrt())
