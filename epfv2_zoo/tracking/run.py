"""Run a model over a recording frame by frame (the KV-cache tracker), and draw the result.

:func:`track` reads one frame of every camera at a time, resizes each view to the model's input size with the rig
adjusted exactly as the data loaders do (:func:`epfv2_zoo.data.image_io.fit_rig`), and feeds it with that frame's
headset pose to ``model.stream(rig)``, or to the torch-free runtime on an exported file of the same weights
(``onnx=``: a stream-mode file, or a decoder-mode file with its ``encoder``). Only the predictions stay in memory
(about 2.6 KB per frame for the 26-joint body), so a recording longer than memory is fine. Its outputs equal the
batch forward of the same frames (an exported float32 file's to 1e-4).
:func:`write_visuals` draws an overlay GIF (or MP4) over evenly spaced frames and a 3D plot in the world frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from epfv2_zoo.data.image_io import FitMode, fit_image, fit_rig, read_image
from epfv2_zoo.geometry.rig import Rig
from epfv2_zoo.models.streaming import check_rig_fits
from epfv2_zoo.tracking.output import TrackOutput
from epfv2_zoo.tracking.recording import Recording

Tensor = torch.Tensor


def model_rig(model, recording: Recording, resize_mode: FitMode = "resize") -> tuple[tuple, Rig]:
    """``(per-view resize plans, the recording's rig at the model's input size)``; ``ValueError`` when the rig does
    not fit the model (camera count, channels)."""
    plans, rig = fit_rig(recording.rig, tuple(model.cfg.image_size), resize_mode)
    check_rig_fits(model.cfg, rig)
    return plans, rig


def read_frame(recording: Recording, t: int, plans: Sequence) -> Tensor:
    """Frame ``t``'s views ``(V, C, H, W)`` in [0, 1] at the model's input size."""
    rig = recording.rig
    return torch.stack([fit_image(read_image(recording.image_path(recording.frames[t], v), rig.channels,
                                             (cam.width, cam.height)), plan)
                        for v, (cam, plan) in enumerate(zip(rig.cameras, plans))])


def _array(x: Tensor | np.ndarray | None) -> np.ndarray | None:
    if isinstance(x, np.ndarray):
        return x[0].astype(np.float32)
    return None if x is None else x[0].detach().cpu().float().numpy()


def onnx_tracker(model, rig: Rig, onnx: str | Path, encoder: str | Path | None = None):
    """An ``OnnxTracker`` on ``onnx`` with ``rig``'s calibration whose ``step`` takes the torch frames ``track`` reads;
    ``ValueError`` unless the file was exported from ``model``'s weights."""
    from epfv2_zoo.export.onnx_export import weights_fingerprint
    from epfv2_zoo.runtime import OnnxTracker

    tracker = OnnxTracker(onnx, rig=rig.to_dict(), encoder=encoder)
    exported = dict(tracker.session.get_modelmeta().custom_metadata_map).get("epfv2.weights")
    ours = weights_fingerprint(model)
    if exported != ours:
        raise ValueError(f"{onnx} was exported from other weights than model {model.cfg.name!r} (fingerprint "
                         f"{exported}, the model's {ours}): pass the --model it was exported from")
    return _NumpyFrames(tracker)


class _NumpyFrames:
    """``step(images, world_from_headset)`` on the torch frames :func:`track` reads, for an ``OnnxTracker``."""

    def __init__(self, tracker) -> None:
        self.tracker = tracker

    def step(self, images: Tensor, world_from_headset: Tensor):
        return self.tracker.step(images.numpy(), world_from_headset.numpy())


@torch.no_grad()
def track(model, recording: Recording, *, model_name: str = "", resize_mode: FitMode = "resize",
          progress: bool = True, compile: bool | str = False, onnx: str | Path | None = None,
          encoder: str | Path | None = None) -> TrackOutput:
    """Stream every frame of ``recording`` through ``model`` (module docstring); ``compile``: as in
    ``model.stream(rig, compile=...)`` (the first frame compiles the step, about a minute on a CPU); ``onnx``
    (and ``encoder``): run an exported file of ``model``'s weights with the torch-free runtime instead."""
    plans, rig = model_rig(model, recording, resize_mode)
    model.eval()
    if onnx is not None and compile:
        raise ValueError("compile= is for the torch tracker; an exported file runs in onnxruntime (omit one)")
    if onnx is None and encoder is not None:
        raise ValueError("encoder= goes with onnx= (a decoder-mode file)")
    tracker = model.stream(rig, compile=compile) if onnx is None else onnx_tracker(model, rig, onnx, encoder)
    t_total, j = recording.num_frames, model.skeleton.num_joints
    steps = range(t_total)
    if progress:
        from tqdm.auto import tqdm

        steps = tqdm(steps, desc="track", unit="frame")
    rows: dict[str, list[np.ndarray]] = {}
    for t in steps:
        out = tracker.step(read_frame(recording, t, plans), recording.world_from_headset[t].float())
        values = {"joints_headset": out.joints_headset, "joints_world": out.joints_world,
                  "proposal_headset": out.proposal, "joint_rotations": getattr(out, "joint_rotations", None),
                  "body_scales": getattr(out, "body_scales", None), "cholesky": out.cholesky}
        for key, value in values.items():
            if value is not None:
                rows.setdefault(key, []).append(_array(value))
    stacked = {k: np.stack(v) for k, v in rows.items()}
    chol = stacked.get("cholesky")
    std = None if chol is None else np.sqrt(np.einsum("tjab,tjab->tj", chol, chol) / 3.0).astype(np.float32)
    assert stacked["joints_headset"].shape == (t_total, j, 3)
    return TrackOutput(model=model_name, skeleton=model.cfg.skeleton, joint_names=list(model.skeleton.joint_names),
                       frames=list(recording.frames), frame_indices=np.asarray(recording.frame_indices, np.int64),
                       world_from_headset=recording.world_from_headset.numpy(), joint_std=std, **stacked)


def write_visuals(model, recording: Recording, output: TrackOutput, out_dir: str | Path, *, frames: int = 30,
                  video: str = "gif", fps: float = 10.0, resize_mode: FitMode = "resize") -> list[Path]:
    """``overlay.gif`` (or ``.mp4``): every view with the predicted 2D skeleton and the 3D view, over ``frames``
    evenly spaced frames; ``trajectory.png``: the headset path and the skeleton at a few frames, world frame."""
    from epfv2_zoo.geometry.rig import project_to_views
    from epfv2_zoo.viz import render_sequence, save_figure
    from epfv2_zoo.viz.io import Predictions

    if video not in ("gif", "mp4"):
        raise ValueError(f"video must be 'gif' or 'mp4', got {video!r}")
    out_dir = Path(out_dir)
    plans, rig = model_rig(model, recording, resize_mode)
    picks = np.unique(np.linspace(0, output.num_frames - 1, num=min(frames, output.num_frames)).round().astype(int))
    images = torch.stack([read_frame(recording, int(t), plans) for t in picks])
    joints = torch.from_numpy(output.joints_headset[picks]).float()
    pixels, valid = project_to_views(rig.to_batch(1), joints[None])
    preds = Predictions(skeleton=output.skeleton, pred_headset=joints, images=images, pred_2d=pixels[0],
                        pred_2d_valid=valid[0], cholesky=None if output.cholesky is None else output.cholesky[picks])
    overlay = render_sequence([preds.frame(k) for k in range(len(picks))], out_dir / f"overlay.{video}", fps=fps)
    trajectory = save_figure(trajectory_figure(output, picks[:: max(len(picks) // 5, 1)]), out_dir / "trajectory.png")
    return [overlay, trajectory]


def trajectory_figure(output: TrackOutput, frames: Sequence[int]):
    """The headset trajectory (world frame) with the predicted skeleton at ``frames``."""
    from epfv2_zoo.viz.skeleton3d import draw_skeleton_3d, set_equal_3d, to_display
    from epfv2_zoo.viz.style import new_figure

    fig = new_figure(6.0, 5.0)
    ax = fig.add_subplot(projection="3d")
    for t in frames:
        draw_skeleton_3d(output.joints_world[t], skeleton=output.skeleton, ax=ax, frame="world",
                         world_from_headset=output.world_from_headset[t], title="")
    path = to_display(output.world_from_headset[:, :3, 3])
    ax.plot(path[:, 0], path[:, 1], path[:, 2], color="0.3", linewidth=1.0)
    set_equal_3d(ax, np.concatenate([path, to_display(output.joints_world[list(frames)].reshape(-1, 3))]))
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    ax.legend(unique.values(), unique.keys(), fontsize=7, loc="upper left")
    ax.set_title(f"{output.model}: {output.num_frames} frames, skeleton at {len(frames)} of them (world frame)",
                 fontsize=9)
    return fig


def write_track_rrd(model, recording: Recording, output: TrackOutput, path: str | Path, *,
                    resize_mode: FitMode = "resize") -> Path:
    """A Rerun recording of a tracked recording: every frame's views (read again, one at a time, as the model saw
    them), the predicted body and its uncertainty in the world frame, the headset and its cameras."""
    from epfv2_zoo.viz.rerun_log import RerunSequence, write_rrd

    plans, rig = model_rig(model, recording, resize_mode)
    seq = RerunSequence(skeleton=output.skeleton, rig=rig, world_from_headset=output.world_from_headset,
                        pred_headset=output.joints_headset, cholesky=output.cholesky,
                        images=lambda t: read_frame(recording, t, plans).numpy(), frame_indices=output.frame_indices)
    return write_rrd(path, seq, recording_name=f"{output.model} on {recording.folder.name}")
