"""A Rerun recording (``.rrd``) of a sequence: every view, the 3D body, the headset, the uncertainty, on one timeline.

Open it with the Rerun viewer (``rerun out.rrd``, or drag it into https://rerun.io/viewer). ``rerun-sdk`` is an
optional extra: ``pip install 'epfv2_zoo[viz]'``. Entities (metres; ``world`` is the world frame of the poses):

=================================  ======================================================================
entity                             what
=================================  ======================================================================
``world/headset``                  the headset pose per frame (``Transform3D`` = ``world_from_headset``)
``world/headset/<camera>``         each camera's pose (static ``headset_from_camera``) and a frustum
                                   (``Pinhole`` from fx, fy, cx, cy: exact for pinhole cameras, the
                                   field-of-view sketch of a fisheye)
``world/headset_path``             the whole headset trajectory (static line strip)
``world/prediction``               predicted joints (``Points3D``) and ``world/prediction/bones``
``world/prediction/uncertainty``   per-joint 1-sigma ellipsoids from the Cholesky factors (``Ellipsoids3D``)
``world/ground_truth``             labelled joints and ``world/ground_truth/bones`` (when labels exist)
``cameras/<camera>/image``         the view the model saw (JPEG-compressed), with ``.../prediction`` and
                                   ``.../ground_truth`` 2D joints and bones in the same pixel space
``metrics/mpjpe`` ...              per-frame MPJPE and per-part MPJPE in cm (when labels exist)
=================================  ======================================================================

Timelines: ``frame`` (the frame numbers) and ``time`` (seconds, when timestamps exist).
:func:`read_rrd` reads a recording back with Rerun's own reader (``rerun.chunk.RrdReader``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from epfv2_zoo.body.skeleton import get_skeleton
from epfv2_zoo.errors import MissingExtraError
from epfv2_zoo.viz.style import bones

INSTALL_HINT = "writing a Rerun recording needs rerun-sdk: pip install 'epfv2_zoo[viz]' (or pip install rerun-sdk)"
APPLICATION_ID = "epfv2_zoo"
PRED_RGB, GT_RGB, HEADSET_RGB = (34, 139, 34), (200, 60, 80), (40, 60, 140)


def require_rerun():
    """The ``rerun`` module; :class:`~epfv2_zoo.errors.MissingExtraError` with the one-line install hint when it is
    missing."""
    try:
        import rerun
    except ImportError:
        raise MissingExtraError(INSTALL_HINT) from None
    return rerun


@dataclass
class RerunSequence:
    """What a recording shows (T frames, V views, J joints; metres; headset frame x left, y up, z forward).

    Attributes:
        skeleton: skeleton registry name.
        rig: the :class:`~epfv2_zoo.geometry.rig.Rig` at the size of ``images`` (camera poses, frustums, the
            projection of the prediction), or None (views named ``view<k>``; 2D joints only from ``pred_2d``).
        world_from_headset: ``(T, 4, 4)``.
        pred_headset: ``(T, J, 3)`` predicted joints, or None (data only, e.g. ``epfv2 synth``).
        images: ``(T, V, C, H, W)`` in [0, 1] (uint8 is taken as 0-255), or a function of the frame position
            ``t -> (V, C, H, W)`` (a long recording is read frame by frame, never held whole), or None.
        gt_headset: ``(T, J, 3)`` labels, or None.
        gt_2d, gt_visible: ``(T, V, J, 2)`` px and ``(T, V, J)`` bool labels in each view, or None.
        pred_2d, pred_2d_valid: the prediction in each view, when given instead of projected through ``rig``.
        cholesky: ``(T, J, 3, 3)`` per-joint Cholesky factors (headset frame, m), or None.
        frame_indices: ``(T,)`` frame numbers (default 0..T-1); timestamps: ``(T,)`` seconds, or None.
    """

    skeleton: str
    rig: Any
    world_from_headset: np.ndarray
    pred_headset: np.ndarray | None = None
    images: np.ndarray | Callable[[int], np.ndarray] | None = None
    gt_headset: np.ndarray | None = None
    gt_2d: np.ndarray | None = None
    gt_visible: np.ndarray | None = None
    cholesky: np.ndarray | None = None
    pred_2d: np.ndarray | None = None
    pred_2d_valid: np.ndarray | None = None
    frame_indices: np.ndarray | None = None
    timestamps: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.world_from_headset = np.asarray(self.world_from_headset, dtype=np.float64)
        t = self.world_from_headset.shape[0]
        if self.world_from_headset.shape != (t, 4, 4) or t == 0:
            raise ValueError(f"world_from_headset must be (T, 4, 4) with T >= 1, got {self.world_from_headset.shape}")
        j = get_skeleton(self.skeleton).num_joints
        for name, tail in (("pred_headset", (j, 3)), ("gt_headset", (j, 3)), ("cholesky", (j, 3, 3))):
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(value, dtype=np.float64)
                if value.shape != (t, *tail):
                    raise ValueError(f"{name} must be {(t, *tail)}, got {value.shape}")
                setattr(self, name, value)
        if self.images is not None and not callable(self.images):
            images = np.asarray(self.images)
            views = self.rig.num_views if self.rig is not None else images.shape[1]
            if images.ndim != 5 or images.shape[:2] != (t, views):
                raise ValueError(f"images must be (T={t}, V={views}, C, H, W), got {images.shape}")
            self.images = images
        self.frame_indices = np.arange(t) if self.frame_indices is None else np.asarray(self.frame_indices)
        if self.frame_indices.shape != (t,):
            raise ValueError(f"frame_indices must be ({t},), got {self.frame_indices.shape}")

    @property
    def num_frames(self) -> int:
        return self.world_from_headset.shape[0]

    def camera_names(self, views: int) -> list[str]:
        return list(self.rig.camera_names) if self.rig is not None else [f"view{v}" for v in range(views)]


def _to_world(world_from_headset: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ world_from_headset[:3, :3].T + world_from_headset[:3, 3]


def ellipsoids(world_from_headset: np.ndarray, cholesky: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1-sigma half sizes ``(J, 3)`` (m) and rotations ``(J, 3, 3)`` (world frame, proper) of ``L L^T`` per joint."""
    rot = world_from_headset[:3, :3]
    cov = rot @ (cholesky @ np.swapaxes(cholesky, -1, -2)) @ rot.T
    values, vectors = np.linalg.eigh(cov)
    vectors = vectors.copy()
    flip = np.linalg.det(vectors) < 0
    vectors[flip, :, 0] *= -1  # a rotation, not a reflection
    return np.sqrt(np.clip(values, 0.0, None)), vectors


def _xyzw(rotations: np.ndarray) -> np.ndarray:
    import torch

    from epfv2_zoo.geometry.rotations import matrix_to_quaternion

    wxyz = matrix_to_quaternion(torch.from_numpy(rotations)).numpy()
    return np.concatenate([wxyz[..., 1:], wxyz[..., :1]], axis=-1)


def _strips(points: np.ndarray, pairs: list[tuple[int, int]]) -> list[np.ndarray]:
    return [points[[a, b]] for a, b in pairs]


def _log_cameras(rr, rec, rig) -> None:
    for cam in rig.cameras:
        pose = np.asarray(cam.headset_from_camera, dtype=np.float64)
        rec.log(f"world/headset/{cam.name}", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]), static=True)
        names = cam.camera_model.param_names
        if names[:4] != ("fx", "fy", "cx", "cy"):
            continue  # OCamCalib: no focal length to sketch a frustum with; the pose is logged
        fx, fy, cx, cy = (float(v) for v in cam.params[:4])
        rec.log(f"world/headset/{cam.name}", rr.Pinhole(focal_length=[fx, fy], principal_point=[cx, cy],
                                                         width=cam.width, height=cam.height, image_plane_distance=0.1),
                static=True)


def _log_image(rr, rec, name: str, image: np.ndarray) -> None:
    pixels = image if image.dtype == np.uint8 else np.round(np.clip(image, 0, 1) * 255).astype(np.uint8)
    hwc = np.moveaxis(pixels, 0, -1)
    hwc = hwc[..., 0] if hwc.shape[-1] == 1 else hwc
    rec.log(f"cameras/{name}/image", rr.Image(hwc).compress(jpeg_quality=90))


def write_rrd(path: str | Path, seq: RerunSequence, *, recording_name: str | None = None) -> Path:
    """Write ``seq`` as a Rerun recording at ``path`` (entities: module docstring)."""
    rr = require_rerun()
    import torch

    from epfv2_zoo.geometry.rig import project_to_views
    from epfv2_zoo.metrics.functional import mpjpe, per_part_mpjpe

    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"a Rerun recording is a .rrd file, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    skeleton = get_skeleton(seq.skeleton)
    pairs = bones(skeleton)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=None)
    rec.save(str(path))
    if recording_name:
        rec.send_recording_name(recording_name)
    if seq.rig is not None:
        _log_cameras(rr, rec, seq.rig)
    rec.log("world/headset_path", rr.LineStrips3D([seq.world_from_headset[:, :3, 3]], colors=[HEADSET_RGB]),
            static=True)
    rig_batch = seq.rig.to_batch(1, dtype=torch.float64) if seq.rig is not None else None
    groups = dict(skeleton.part_groups)
    for t in range(seq.num_frames):
        rec.set_time("frame", sequence=int(seq.frame_indices[t]))
        if seq.timestamps is not None:
            rec.set_time("time", duration=float(seq.timestamps[t]))
        pose = seq.world_from_headset[t]
        rec.log("world/headset", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
        for kind, joints, rgb in (("prediction", seq.pred_headset, PRED_RGB), ("ground_truth", seq.gt_headset, GT_RGB)):
            if joints is None:
                continue
            world = _to_world(pose, joints[t])
            rec.log(f"world/{kind}", rr.Points3D(world, colors=[rgb], radii=0.012))
            rec.log(f"world/{kind}/bones", rr.LineStrips3D(_strips(world, pairs), colors=[rgb]))
        if seq.cholesky is not None and seq.pred_headset is not None:
            half, rot = ellipsoids(pose, seq.cholesky[t])
            rec.log("world/prediction/uncertainty", rr.Ellipsoids3D(
                centers=_to_world(pose, seq.pred_headset[t]), half_sizes=half, quaternions=_xyzw(rot),
                colors=[(*PRED_RGB, 80)], fill_mode="solid"))
        if seq.images is not None:
            views = seq.images(t) if callable(seq.images) else seq.images[t]
            pred_2d = pred_valid = None
            if seq.pred_2d is not None:
                pred_2d = seq.pred_2d[t]
                pred_valid = seq.pred_2d_valid[t] if seq.pred_2d_valid is not None else np.ones(pred_2d.shape[:2], bool)
            elif seq.pred_headset is not None and rig_batch is not None:
                pixels, valid = project_to_views(rig_batch, torch.from_numpy(seq.pred_headset[t])[None])
                pred_2d, pred_valid = pixels[0].numpy(), valid[0].numpy()
            for v, name in enumerate(seq.camera_names(len(views))):
                _log_image(rr, rec, name, np.asarray(views[v]))
                if pred_2d is not None:
                    pts = pred_2d[v]
                    ok = pred_valid[v]
                    rec.log(f"cameras/{name}/prediction", rr.Points2D(pts[ok], colors=[PRED_RGB], radii=1.5))
                    rec.log(f"cameras/{name}/prediction/bones", rr.LineStrips2D(
                        [pts[[a, b]] for a, b in pairs if ok[a] and ok[b]], colors=[PRED_RGB]))
                if seq.gt_2d is not None:
                    pts = seq.gt_2d[t, v]
                    ok = seq.gt_visible[t, v] if seq.gt_visible is not None else np.ones(len(pts), bool)
                    rec.log(f"cameras/{name}/ground_truth", rr.Points2D(pts[ok], colors=[GT_RGB], radii=1.5))
                    rec.log(f"cameras/{name}/ground_truth/bones", rr.LineStrips2D(
                        [pts[[a, b]] for a, b in pairs if ok[a] and ok[b]], colors=[GT_RGB]))
        if seq.pred_headset is not None and seq.gt_headset is not None:
            p, g = torch.from_numpy(seq.pred_headset[t])[None, None], torch.from_numpy(seq.gt_headset[t])[None, None]
            rec.log("metrics/mpjpe", rr.Scalars(100.0 * float(mpjpe(p, g))))
            for part, value in per_part_mpjpe(p, g, groups).items():
                rec.log(f"metrics/mpjpe/{part}", rr.Scalars(100.0 * float(value)))
    rec.flush()
    del rec  # closes the file sink
    return path


def sequence_from_batch(batch: Any, rig: Any, output: Any = None, skeleton: str = "egobody3m",
                        fps: float | None = 30.0, sample: int = 0) -> RerunSequence:
    """A :class:`RerunSequence` of one sample of an :class:`~epfv2_zoo.data.batch.EgoBatch` (its images, poses and
    labels; ``rig`` the :class:`~epfv2_zoo.geometry.rig.Rig` of its views, or None) and, when given, the model's
    ``EPFv2Output`` for it; ``fps`` makes the ``time`` timeline (None: none)."""

    def pick(x):
        return None if x is None else x[sample].detach().cpu().double().numpy()

    frames = pick(batch.frame_indices)
    poses = pick(batch.world_from_headset)
    if poses is None:  # single-frame data without a headset pose: the headset frame is the world
        poses = np.broadcast_to(np.eye(4), (batch.images.shape[1], 4, 4)).copy()
    return RerunSequence(
        skeleton=skeleton, rig=rig, world_from_headset=poses,
        pred_headset=None if output is None else pick(output.joints_headset),
        images=batch.images[sample].detach().cpu().float().numpy(), gt_headset=pick(batch.joints_headset),
        gt_2d=pick(batch.joints_2d), gt_visible=None if batch.visibility is None else
        batch.visibility[sample].cpu().numpy(), cholesky=None if output is None else pick(output.cholesky),
        frame_indices=None if frames is None else frames.astype(np.int64),
        timestamps=None if fps is None or frames is None else frames / fps)


def read_rrd(path: str | Path) -> dict[str, dict[str, list]]:
    """``{entity path: {column: values}}`` of a recording, read with Rerun's own reader (``rerun.chunk``); the
    timelines are columns too (``frame``; ``time`` in seconds)."""
    require_rerun()
    from rerun.chunk import RrdReader

    import pyarrow as pa

    out: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(str(path)).store().stream():
        batch = chunk.to_record_batch()
        columns = out.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            if name in ("rerun.controls.RowId", "log_time"):  # Rerun's own bookkeeping
                continue
            column = batch.column(name)
            if pa.types.is_duration(column.type):  # the time timeline, back in seconds
                values = [None if v is None else v / 1e9 for v in column.cast(pa.int64()).to_pylist()]
            else:
                values = column.to_pylist()
            columns.setdefault(name, []).extend(values)
    return out


__all__ = ["INSTALL_HINT", "RerunSequence", "ellipsoids", "read_rrd", "require_rerun", "sequence_from_batch",
           "write_rrd"]
