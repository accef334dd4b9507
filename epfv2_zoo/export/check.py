"""Check an exported ONNX file against the eager model with onnxruntime (CPU).

The reference is the model's own eager code path (``EPFv2.forward`` / ``EPFv2.forward_step`` with a ``RigBatch``
and ``StreamState``), not the export wrapper, so the check also covers the wrapper's export-friendly pieces.
Cases, each at a batch size other than the export's (so the dynamic batch axis is exercised):

* ``random``: uniform random images, independent random headset poses, per-sample jittered camera poses;
* ``synthetic``: drifting textures and a smooth walking trajectory (:func:`~epfv2_zoo.export.inputs.synthetic_clip`).

In stream mode each case is a sequence longer than the temporal window, the graph's ``next_*`` state outputs fed
back as inputs every frame, and every output (pose and state) compared on every frame. A decoder graph
(:mod:`epfv2_zoo.export.split`) is checked the same way, fed ``model.encode``'s features of each frame against the
eager step on the images; an encoder graph's features are compared with ``model.encode`` on every frame.
Differences are max
absolute differences (m for joints; booleans compared as 0/1).

The eager reference runs where the model is (the CPU or a GPU: the inputs are made on the CPU and moved there), with
TF32 off, and its outputs are brought to the CPU before they are compared (:mod:`epfv2_zoo.export.device`), so that a
difference above the tolerance is the graph's and not the GPU's arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from epfv2_zoo.errors import require
from epfv2_zoo.export import PER_FRAME
from epfv2_zoo.export.device import exact_float32, model_device, to_numpy
from epfv2_zoo.export.inputs import ClipInputs, random_clip, synthetic_clip
from epfv2_zoo.export.onnx_export import ExportedModel, default_subject
from epfv2_zoo.export.split import make_wrapper
from epfv2_zoo.export.wrappers import StreamExportWrapper
from epfv2_zoo.models.epfv2 import EPFv2

Tensor = torch.Tensor

#: Default agreement tolerance (max abs difference).
DEFAULT_TOLERANCE = 1e-4


@dataclass
class CheckReport:
    """Max abs differences between onnxruntime and eager, per output and per case."""

    mode: str
    onnxruntime_version: str
    tolerance: float
    batch_size: int
    frames: int  # clip length, or the number of streamed frames per case
    max_abs_diff: dict[str, float] = field(default_factory=dict)  # output name -> max over cases and frames
    cases: dict[str, float] = field(default_factory=dict)  # case name -> max over outputs and frames

    @property
    def worst(self) -> float:
        return max(self.max_abs_diff.values(), default=0.0)

    @property
    def passed(self) -> bool:
        return self.worst <= self.tolerance

    def summary(self) -> str:
        """A few lines for the console."""
        what = {"clip": f"{self.frames}-frame clips", "encoder": f"{self.frames} frames"}.get(
            self.mode, f"{self.frames} streamed frames")
        lines = [f"onnxruntime {self.onnxruntime_version}: {self.mode} mode, batch {self.batch_size}, {what} per case",
                 "  cases: " + ", ".join(f"{k} {v:.2e}" for k, v in self.cases.items())]
        lines += [f"  {name:<22} max abs diff {diff:.2e}" for name, diff in self.max_abs_diff.items()]
        verdict = "PASS" if self.passed else "FAIL"
        lines.append(f"  {verdict}: worst {self.worst:.2e} (tolerance {self.tolerance:.0e})")
        return "\n".join(lines)


def ort_session(path, threads: int | None = None, spinning: bool = True):
    """An onnxruntime CPU session; ``threads`` sets ``intra_op_num_threads`` and ``spinning=False`` sets
    ``session.intra_op.allow_spinning = 0`` (no busy-waiting threads when torch shares the process)."""
    ort = require("onnxruntime")

    options = ort.SessionOptions()
    if threads is not None:
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1
    if not spinning:
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return ort.InferenceSession(str(path), sess_options=options, providers=["CPUExecutionProvider"])


def _diff(a: Tensor, b: np.ndarray) -> float:
    return float((a.detach().cpu().double() - torch.from_numpy(np.asarray(b)).double()).abs().max())


def _feed(session, names, values) -> dict[str, np.ndarray]:
    """The inputs the graph declares: an input the model never reads (the rig of the LSTM baseline, which only the
    unexported 2D proposal uses) is pruned from the graph by the exporter."""
    declared = {i.name for i in session.get_inputs()}
    return {n: np.asarray(x) for n, x in zip(names, values) if n in declared}


def _check_clip(model: EPFv2, wrapper, session, clip: ClipInputs, tick) -> dict[str, float]:
    subject = default_subject(wrapper, clip.images.shape[0])
    flat = wrapper.flat_inputs(clip.images, clip.world_from_headset, clip.rig, subject)
    got = session.run(wrapper.output_names, _feed(session, wrapper.input_names, [to_numpy(x) for x in flat]))
    pose = clip.world_from_headset if wrapper.needs_pose else None
    with torch.no_grad():
        out = model(clip.images, clip.rig, pose, subject=subject)
    tick(clip.images.shape[1])
    return {n: _diff(getattr(out, n), g) for n, g in zip(wrapper.output_names, got)}


def _check_stream(model: EPFv2, wrapper: StreamExportWrapper, session, clip: ClipInputs, tick) -> dict[str, float]:
    b, t = clip.images.shape[:2]
    state = model.init_stream_state(b, device=clip.images.device)
    ort_state = [to_numpy(s) for s in wrapper.state_to_tensors(state)]
    n_pose = len(wrapper.pose_outputs)
    diffs = dict.fromkeys(wrapper.output_names, 0.0)
    subject = default_subject(wrapper, b)
    for k in range(t):
        images, pose = clip.frame(k)
        flat = [to_numpy(x) for x in wrapper.flat_inputs(images, pose, clip.rig, subject)] + list(ort_state)
        got = session.run(wrapper.output_names, _feed(session, wrapper.input_names, flat))
        with torch.no_grad():
            out, state = model.forward_step(images, clip.rig, pose if wrapper.needs_pose else None, state, subject)
        ref = [getattr(out, n)[:, 0] for n in wrapper.pose_outputs] + wrapper.state_to_tensors(state)
        for name, r, g in zip(wrapper.output_names, ref, got):
            diffs[name] = max(diffs[name], _diff(r, g))
        ort_state = got[n_pose:]
        tick(1)
    return diffs


def _check_encoder(model: EPFv2, session, clip: ClipInputs, tick) -> dict[str, float]:
    worst = 0.0
    for k in range(clip.images.shape[1]):
        images = clip.images[:, k]
        (got,) = session.run(["features"], {"images": to_numpy(images)})
        with torch.no_grad():
            worst = max(worst, _diff(model.encode(images[:, None])[0][:, 0], got))
        tick(1)
    return {"features": worst}


def check_export(model: EPFv2, exported: ExportedModel, *, batch_size: int = 2, frames: int | None = None,
                 tolerance: float = DEFAULT_TOLERANCE, seed: int = 0, threads: int | None = None,
                 progress: bool = False) -> CheckReport:
    """Run ``exported`` with onnxruntime and the eager ``model`` on the same inputs; report the differences.

    Args:
        model: the float32 model that was exported (run in eval mode; its training flag is restored), on its own
            device (module docstring).
        exported: what :func:`~epfv2_zoo.export.onnx_export.export_onnx` returned.
        batch_size: batch of the check inputs (the export used 1, so 2 tests the dynamic batch axis).
        frames: per-frame modes: frames per sequence (default ``window + 4``, longer than the window); clip mode:
            ignored (the graph's T).
        tolerance: the pass threshold on the max abs difference.
        seed: input seed.
        threads: onnxruntime ``intra_op_num_threads`` (default: its own).
        progress: a progress bar (tqdm, on stderr) over the frames of the cases.
    """
    from tqdm.auto import tqdm

    ort = require("onnxruntime")

    was_training = model.training
    model.eval()
    try:
        with exact_float32():  # a decoder wrapper's Psi comes out of model.encode
            wrapper = make_wrapper(model, exported.rig, exported.mode)
        session = ort_session(exported.path, threads=threads)
        per_frame = exported.mode in PER_FRAME
        t = (frames or model.cfg.decoder.window + 4) if per_frame else exported.frames
        args = (exported.rig, batch_size, t, exported.height, exported.width)
        device = model_device(model)
        clips = {"random": random_clip(*args, seed=seed).to(device),
                 "synthetic": synthetic_clip(*args, seed=seed + 1).to(device)}
        report = CheckReport(mode=exported.mode, onnxruntime_version=ort.__version__, tolerance=tolerance,
                             batch_size=batch_size, frames=t)
        with exact_float32(), tqdm(total=len(clips) * t, desc=f"check ({exported.mode})", unit="frame",
                                   leave=False, disable=not progress) as bar:
            for case, clip in clips.items():
                if isinstance(wrapper, StreamExportWrapper):  # the decoder's too
                    diffs = _check_stream(model, wrapper, session, clip, bar.update)
                elif exported.mode == "encoder":
                    diffs = _check_encoder(model, session, clip, bar.update)
                else:
                    diffs = _check_clip(model, wrapper, session, clip, bar.update)
                report.cases[case] = max(diffs.values())
                for name, d in diffs.items():
                    report.max_abs_diff[name] = max(report.max_abs_diff.get(name, 0.0), d)
        return report
    finally:
        model.train(was_training)
