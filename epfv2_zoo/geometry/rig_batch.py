"""Batched camera rigs (:class:`RigBatch`) and projection of headset-frame points into every view.

Conventions: ``headset_from_camera`` maps camera-frame points (OpenCV axes) to the headset frame
(x left, y up, z forward), metres. Pixels have their centres at integer coordinates, so an image of
width ``W`` spans ``[-0.5, W - 0.5]``; :func:`normalize_pixels` maps that span to ``[-1, 1]``, the
convention of ``torch.nn.functional.grid_sample(..., align_corners=False)``.

Shapes: ``B`` samples, ``V`` views, ``*`` any extra axes (e.g. time ``T``), ``J`` / ``N`` points.
A batch may mix rigs and camera models: each view carries a model id into the static
``model_names`` tuple and its parameters zero-padded to the longest model's count ``P_max``.

Projection into every view runs one call per camera model over all of its views (not one per camera).
:class:`ViewProjector` holds what depends on the rig alone (``camera_from_headset``, the views of each model, each
model's parameter-only validity constants such as the pinhole's monotonic radius): a streaming tracker builds it
once per rig, :func:`project_to_views` once per call, and both then run the same arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol, Sequence

import torch

from epfv2_zoo.geometry.cameras import get_camera_model
from epfv2_zoo.geometry.transforms import invert_transform

Tensor = torch.Tensor


class CameraSpec(Protocol):
    """What :meth:`RigBatch.from_rigs` reads of a camera (:class:`epfv2_zoo.geometry.rig.Camera` has it). A
    protocol rather than the class itself, because ``rig`` builds on this module."""

    model: str
    params: Sequence[float]
    width: int
    height: int
    headset_from_camera: Sequence[Sequence[float]]


class RigSpec(Protocol):
    """What :meth:`RigBatch.from_rigs` reads of a rig (:class:`epfv2_zoo.geometry.rig.Rig` has it)."""

    name: str
    cameras: Sequence[CameraSpec]

    @property
    def num_views(self) -> int: ...


@dataclass
class RigBatch:
    """A batch of rigs as tensors (not frozen, so Lightning can move it between devices).

    Attributes:
        model_ids: ``(B, V)`` long, index into ``model_names``.
        params: ``(B, V, P_max)`` float, each view's model parameters, zero-padded.
        image_size: ``(B, V, 2)`` float, ``(width, height)`` in pixels.
        headset_from_camera: ``(B, V, 4, 4)`` float, metres.
        model_names: the camera-model registry names indexed by ``model_ids`` (static).
    """

    model_ids: Tensor
    params: Tensor
    image_size: Tensor
    headset_from_camera: Tensor
    model_names: tuple[str, ...]

    def __post_init__(self) -> None:
        self.model_names = tuple(self.model_names)
        if self.model_ids.dim() != 2:
            raise ValueError(f"RigBatch.model_ids must be (B, V), got {tuple(self.model_ids.shape)}")
        bv = tuple(self.model_ids.shape)
        expected = {"params": None, "image_size": (2,), "headset_from_camera": (4, 4)}
        for field, tail in expected.items():
            shape = tuple(getattr(self, field).shape)
            if shape[:2] != bv or (tail is not None and shape[2:] != tail) or (tail is None and len(shape) != 3):
                raise ValueError(f"RigBatch.{field} has shape {shape}, inconsistent with model_ids (B, V) = {bv}")
        for name in self.model_names:
            get_camera_model(name)
        p_max = max(get_camera_model(n).num_params() for n in self.model_names)
        if self.params.shape[-1] < p_max:
            raise ValueError(f"RigBatch.params has {self.params.shape[-1]} entries per view; models need {p_max}")

    @property
    def batch_size(self) -> int:
        return self.model_ids.shape[0]

    @property
    def num_views(self) -> int:
        return self.model_ids.shape[1]

    @classmethod
    def from_rigs(cls, rigs: Sequence[RigSpec], dtype: torch.dtype = torch.float32,
                  device: torch.device | str | None = None) -> RigBatch:
        """Stack ``rigs`` (one per sample, all with the same number of views) into a batch."""
        if not rigs:
            raise ValueError("RigBatch.from_rigs needs at least one rig")
        views = {r.num_views for r in rigs}
        if len(views) != 1:
            raise ValueError(
                "RigBatch.from_rigs needs rigs with the same number of views, got "
                + ", ".join(f"{r.name!r}: {r.num_views}" for r in rigs)
            )
        names: list[str] = []
        for rig in rigs:
            for cam in rig.cameras:
                if cam.model not in names:
                    names.append(cam.model)
        p_max = max(get_camera_model(n).num_params() for n in names)
        ids, params, sizes, poses = [], [], [], []
        for rig in rigs:
            ids.append([names.index(c.model) for c in rig.cameras])
            params.append([list(c.params) + [0.0] * (p_max - len(c.params)) for c in rig.cameras])
            sizes.append([[c.width, c.height] for c in rig.cameras])
            poses.append([c.headset_from_camera for c in rig.cameras])
        return cls(
            model_ids=torch.tensor(ids, dtype=torch.long, device=device),
            params=torch.tensor(params, dtype=dtype, device=device),
            image_size=torch.tensor(sizes, dtype=dtype, device=device),
            headset_from_camera=torch.tensor(poses, dtype=dtype, device=device),
            model_names=tuple(names),
        )

    @classmethod
    def cat(cls, batches: Sequence[RigBatch]) -> RigBatch:
        """Concatenate along the batch axis (same V); model ids are remapped onto the merged ``model_names``
        and parameters re-padded. Dtype and device follow the first batch."""
        if not batches:
            raise ValueError("RigBatch.cat needs at least one batch")
        views = {b.num_views for b in batches}
        if len(views) != 1:
            raise ValueError(f"RigBatch.cat needs the same number of views, got {sorted(views)}")
        names: list[str] = []
        for b in batches:
            names += [n for n in b.model_names if n not in names]
        p_max = max(b.params.shape[-1] for b in batches)
        first = batches[0].params
        ids, params = [], []
        for b in batches:
            remap = torch.tensor([names.index(n) for n in b.model_names], dtype=torch.long, device=first.device)
            ids.append(remap[b.model_ids.to(first.device)])
            p = b.params.to(first)
            params.append(torch.nn.functional.pad(p, (0, p_max - p.shape[-1])))
        return cls(
            model_ids=torch.cat(ids),
            params=torch.cat(params),
            image_size=torch.cat([b.image_size.to(first) for b in batches]),
            headset_from_camera=torch.cat([b.headset_from_camera.to(first) for b in batches]),
            model_names=tuple(names),
        )

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> RigBatch:
        """Move to ``device`` and/or cast the float tensors to ``dtype`` (``model_ids`` stay long)."""
        return RigBatch(
            model_ids=self.model_ids.to(device=device),
            params=self.params.to(device=device, dtype=dtype),
            image_size=self.image_size.to(device=device, dtype=dtype),
            headset_from_camera=self.headset_from_camera.to(device=device, dtype=dtype),
            model_names=self.model_names,
        )


def _view_shaped(x: Tensor, num_extra: int) -> Tensor:
    """``(B, V, ...)`` to ``(B, 1 x num_extra, V, ...)`` for broadcasting against ``(B, *, V, ...)``."""
    return x.reshape(x.shape[0], *([1] * num_extra), *x.shape[1:])


def _matching(rig: RigBatch, like: Tensor) -> RigBatch:
    if rig.params.dtype == like.dtype and rig.params.device == like.device:
        return rig
    return rig.to(device=like.device, dtype=like.dtype)


class _ModelViews(NamedTuple):
    """One camera model's views of a rig: ``index`` into the flattened ``(B * V)`` views (None: every view, a
    single-model rig), their parameters ``(B, V, P)`` or ``(n, P)``, and ``project``'s domain constants or None."""

    cls: type
    index: Tensor | None
    params: Tensor
    domain: Tensor | None


def _model_views(rig: RigBatch, with_domain: bool) -> list[_ModelViews]:
    if len(rig.model_names) == 1:
        cls = get_camera_model(rig.model_names[0])
        params = rig.params[..., : cls.num_params()]
        return [_ModelViews(cls, None, params, cls.domain(params) if with_domain else None)]
    b, v = rig.model_ids.shape
    ids = rig.model_ids.reshape(-1)
    flat = rig.params.reshape(b * v, -1)
    groups = []
    for i, name in enumerate(rig.model_names):
        idx = torch.nonzero(ids == i).squeeze(-1)
        if idx.numel() == 0:
            continue
        cls = get_camera_model(name)
        params = flat.index_select(0, idx)[:, : cls.num_params()]
        groups.append(_ModelViews(cls, idx, params, cls.domain(params) if with_domain else None))
    return groups


def _per_model(groups: list[_ModelViews], inputs: Tensor, method: str) -> tuple[Tensor, Tensor]:
    """Apply ``Model.<method>(params, x)`` per view to ``inputs (B, *, V, N, C)``; returns ``(B, *, V, N, D)``, mask.

    One model: a single broadcast call. Several: each model runs only on its own views (gathered with
    ``index_select``), so no model ever sees another model's parameters (which could produce NaN).
    """
    extra = inputs.dim() - 4
    if groups[0].index is None:
        g = groups[0]
        kwargs = {} if g.domain is None else {"domain": _view_shaped(g.domain, extra)}
        return getattr(g.cls, method)(_view_shaped(g.params, extra), inputs, **kwargs)
    x = inputs.movedim(-3, 1)  # (B, V, *, N, C)
    shape = x.shape
    x = x.reshape(shape[0] * shape[1], -1, shape[-1])
    out, mask = None, torch.zeros(x.shape[:2], dtype=torch.bool, device=x.device)
    for g in groups:
        kwargs = {} if g.domain is None else {"domain": g.domain}
        val, ok = getattr(g.cls, method)(g.params, x.index_select(0, g.index), **kwargs)
        if out is None:
            out = x.new_zeros(*x.shape[:2], val.shape[-1])
        out = out.index_copy(0, g.index, val)
        mask = mask.index_copy(0, g.index, ok)
    assert out is not None  # model_ids always index some model
    out = out.reshape(*shape[:-1], out.shape[-1]).movedim(1, -3)
    return out, mask.reshape(shape[:-1]).movedim(1, -2)


class ViewProjector:
    """:func:`project_to_views` for one :class:`RigBatch`, with the rig's own work done at construction.

    Built from ``rig`` (its dtype and device): ``camera_from_headset`` of every view, the views of each camera model
    and each model's ``domain`` constants. Differentiable with respect to ``rig.params`` and
    ``rig.headset_from_camera`` as long as the graph built here is alive (a tracker builds one under ``no_grad``).
    """

    def __init__(self, rig: RigBatch) -> None:
        self.rig = rig
        camera_from_headset = invert_transform(rig.headset_from_camera)  # (B, V, 4, 4)
        self.rotation_t = camera_from_headset[..., :3, :3].transpose(-1, -2)  # (B, V, 3, 3): points @ R^T
        self.translation = camera_from_headset[..., :3, 3]  # (B, V, 3)
        self.groups = _model_views(rig, with_domain=True)
        # The sensor spans [-0.5, W - 0.5] x [-0.5, H - 0.5] (cameras.base.in_image): its upper corner per view.
        self.upper = rig.image_size - 0.5  # (B, V, 2)
        self._cast: ViewProjector | None = None

    def matching(self, like: Tensor) -> ViewProjector:
        """This projector, or one of its rig cast to ``like``'s dtype and device (kept for the next call)."""
        params = self.rig.params
        if params.dtype == like.dtype and params.device == like.device:
            return self
        if self._cast is None or self._cast.rig.params.dtype != like.dtype or self._cast.rig.params.device != like.device:
            self._cast = ViewProjector(self.rig.to(device=like.device, dtype=like.dtype))
        return self._cast

    def project(self, points_headset: Tensor) -> tuple[Tensor, Tensor]:
        """See :func:`project_to_views` (same arguments after the rig, same results)."""
        rig = self.rig
        if points_headset.dim() < 3 or points_headset.shape[-1] != 3 or points_headset.shape[0] != rig.batch_size:
            raise ValueError(
                f"points_headset must be (B={rig.batch_size}, *, J, 3), got {tuple(points_headset.shape)}"
            )
        me = self.matching(points_headset)
        extra = points_headset.dim() - 3
        # apply_transform(camera_from_headset, points): points @ R^T + t, for every view at once.
        points_cam = (points_headset.unsqueeze(-3) @ _view_shaped(me.rotation_t, extra)
                      + _view_shaped(me.translation, extra).unsqueeze(-2))  # (B, *, V, J, 3)
        pixels, valid = _per_model(me.groups, points_cam, "project")
        inside = ((pixels >= -0.5) & (pixels <= _view_shaped(me.upper, extra).unsqueeze(-2))).all(-1)
        return pixels, valid & inside


def project_to_views(rig: RigBatch, points_headset: Tensor) -> tuple[Tensor, Tensor]:
    """Project headset-frame points into every view.

    Args:
        rig: the batch's rigs, ``B`` samples of ``V`` views (cast to the points' dtype/device if needed).
        points_headset: ``(B, *, J, 3)`` points in the headset frame (m); ``*`` any extra axes (e.g. T).

    Returns:
        pixels ``(B, *, V, J, 2)`` (finite everywhere, also for points at a camera centre) and valid
        ``(B, *, V, J)`` bool: the camera model's validity (in front / in its domain) and inside the image.
        Differentiable with respect to the points and ``rig.params`` / ``rig.headset_from_camera``.
    """
    if points_headset.dim() < 3 or points_headset.shape[-1] != 3 or points_headset.shape[0] != rig.batch_size:
        raise ValueError(
            f"points_headset must be (B={rig.batch_size}, *, J, 3), got {tuple(points_headset.shape)}"
        )
    return ViewProjector(_matching(rig, points_headset)).project(points_headset)


class Rays(NamedTuple):
    """Rays in the headset frame (m): ``origins`` (camera centres, an expanded view) and unit ``directions``
    ``(B, *, V, N, 3)``, and ``valid (B, *, V, N)`` (the camera model could unproject the pixel)."""

    origins: Tensor
    directions: Tensor
    valid: Tensor


def unproject_from_views(rig: RigBatch, pixels: Tensor) -> Rays:
    """Back-project pixels ``(B, *, V, N, 2)`` of every view to headset-frame rays (see :class:`Rays`).

    Pixels outside the image are unprojected too (``valid`` only reflects the camera model).
    """
    if pixels.dim() < 4 or pixels.shape[-1] != 2 or pixels.shape[0] != rig.batch_size \
            or pixels.shape[-3] != rig.num_views:
        raise ValueError(
            f"pixels must be (B={rig.batch_size}, *, V={rig.num_views}, N, 2), got {tuple(pixels.shape)}"
        )
    rig = _matching(rig, pixels)
    extra = pixels.dim() - 4
    rays_cam, valid = _per_model(_model_views(rig, with_domain=False), pixels, "unproject")
    pose = _view_shaped(rig.headset_from_camera, extra)  # (B, 1.., V, 4, 4)
    directions = rays_cam @ pose[..., :3, :3].transpose(-1, -2)
    origins = pose[..., :3, 3].unsqueeze(-2).expand_as(directions)
    return Rays(origins, directions, valid)


def view_image_size(rig: RigBatch, pixels: Tensor) -> Tensor:
    """``rig.image_size`` reshaped to ``(B, 1.., V, 1, 2)`` to broadcast with per-view ``pixels (B, *, V, N, 2)``."""
    return _view_shaped(rig.image_size, pixels.dim() - 4).unsqueeze(-2).to(pixels)


def normalize_pixels(pixels: Tensor, image_size: Tensor) -> Tensor:
    """Pixels ``(..., 2)`` to ``[-1, 1]`` image coordinates: ``(u + 0.5) / W * 2 - 1``.

    ``image_size (..., 2)`` = ``(width, height)`` broadcasting with ``pixels`` (for per-view pixels use
    :func:`view_image_size`). The image edges ``-0.5`` and ``W - 0.5`` map to -1 and 1, as
    ``grid_sample(align_corners=False)`` expects.
    """
    return (pixels + 0.5) / image_size * 2.0 - 1.0


def denormalize_pixels(coords: Tensor, image_size: Tensor) -> Tensor:
    """Inverse of :func:`normalize_pixels`: ``[-1, 1]`` coordinates ``(..., 2)`` to pixels."""
    return (coords + 1.0) * 0.5 * image_size - 0.5
