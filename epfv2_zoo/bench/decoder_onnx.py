"""The decoder + heads KV step in onnxruntime: the decoder half of a split export, timed on its own.

The stream-mode file runs the backbone in the same call, whose convolutions are hundreds of times the decoder's
arithmetic, so its latency says nothing about the step. The decoder-mode export (``epfv2 export --mode decoder``,
:mod:`epfv2_zoo.export.split`, what ``OnnxTracker`` runs beside an encoder) takes the backbone's features instead of
the images; here it is timed on what :func:`~epfv2_zoo.bench.decoder_step.steady_state_step` times eagerly and
:func:`~epfv2_zoo.bench.decoder_step.tracker_steady_state_step` compiled: the same frame, features and full cache.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import torch

from epfv2_zoo.bench.timing import frame_inputs, full_cache_state

#: The pose outputs compared with the eager step (m; the Cholesky factor in m as well).
COMPARED = ("joints_headset", "proposal", "cholesky")


def onnx_decoder_step(model, views: int = 4, height: int = 256, width: int = 320, threads: int = 1,
                      batch: int = 1) -> tuple[Callable[[], object], Callable[[], object], float]:
    """``(step, runtime_step, max_diff)``: ``step()`` is one bare onnxruntime call of ``model``'s decoder-mode export
    on the frame, features and full cache of :func:`~epfv2_zoo.bench.decoder_step.steady_state_step` (``batch``
    streams: the graph's batch axis is dynamic);
    ``runtime_step()`` the same frame through ``OnnxTracker.step(features=...)`` (its input checks and state
    handling included, the cache reset to the same full one each call); ``max_diff`` is the largest difference of
    either's :data:`COMPARED` outputs to the eager step's (a graph that differs is not timed silently)."""
    from epfv2_zoo.export.check import ort_session
    from epfv2_zoo.export.onnx_export import export_onnx
    from epfv2_zoo.export.split import make_wrapper
    from epfv2_zoo.runtime import OnnxTracker

    rig, clip, images, pose = frame_inputs(model, views, height, width, batch)
    with tempfile.TemporaryDirectory() as tmp:
        path = export_onnx(model, Path(tmp) / "decoder.onnx", "decoder", rig=rig).path
        session = ort_session(path, threads=threads, spinning=False)  # both hold the graph in memory
        tracker = OnnxTracker(path, threads=threads, batch_size=batch)
    wrapper = make_wrapper(model, rig, "decoder")
    with torch.no_grad():
        state = full_cache_state(model, clip)
        want, _ = model.forward_step(images, clip.rig, pose, state, features=model.encode(images[:, None]))
        flat = wrapper.flat_inputs(images, pose, clip.rig, None, wrapper.state_to_tensors(state))
    taken = {i.name for i in session.get_inputs()}
    feeds = {n: x.numpy() for n, x in zip(wrapper.input_names, flat) if n in taken}
    full = {n: feeds[n] for n in tracker.state_names}
    tracker.rig = {k: feeds[k] for k in tracker.rig}  # the frame's calibration (random_clip jitters the export rig's)

    def runtime_step():
        tracker.state = dict(full)
        return tracker.step(features=feeds["features"], world_from_headset=feeds.get("world_from_headset"))

    got = dict(zip(wrapper.output_names, session.run(None, feeds)))
    stepped = runtime_step()
    diff = max(float(abs(out[k] - getattr(want, k)[:, 0].numpy()).max())
               for out in (got, stepped.__dict__) for k in COMPARED if out.get(k) is not None)
    return (lambda: session.run(None, feeds)), runtime_step, diff
