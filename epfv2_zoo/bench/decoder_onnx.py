"""The decoder + heads KV step exported alone to ONNX and run by onnxruntime: the deployed step's cost.

The stream-mode file (:mod:`epfv2_zoo.export`) runs the backbone in the same call, whose convolutions are hundreds of
times the decoder's arithmetic, so its latency says nothing about the step. Here the graph takes the backbone's
features instead of the images (:class:`DecoderStepExport`), and times what
:func:`~epfv2_zoo.bench.decoder_step.steady_state_step` times eagerly and
:func:`~epfv2_zoo.bench.decoder_step.compiled_steady_state_step` compiled: the same frame, features and full cache.
Bench-only: the exported step is not a format the runtime loads.
"""

from __future__ import annotations

import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import torch

from epfv2_zoo.export.wrappers import StreamExportWrapper

Tensor = torch.Tensor

#: The pose outputs compared with the eager step (m; the Cholesky factor in m as well).
COMPARED = ("joints_headset", "proposal", "cholesky")


class DecoderStepExport(StreamExportWrapper):
    """:class:`StreamExportWrapper` whose graph takes ``features (B, 1, V, L, C)`` and ``pos (L, C)`` (what
    ``model.encode(images[:, None])`` returns) before the wrapper's own inputs, and runs no backbone. The images
    input is then unused, and the exporter drops it."""

    def forward(self, features: Tensor, pos: Tensor, *inputs: Tensor) -> tuple[Tensor, ...]:
        from epfv2_zoo.bench.latency import _precomputed_features

        with _precomputed_features(self.model, (features, pos)):
            return super().forward(*inputs)


def onnx_decoder_step(model, views: int = 4, height: int = 256, width: int = 320,
                      threads: int = 1) -> tuple[Callable[[], object], float]:
    """``(step, max_diff)``: ``step()`` is one onnxruntime call of ``model``'s decoder + heads KV step on the frame,
    features and full cache of :func:`~epfv2_zoo.bench.decoder_step.steady_state_step`; ``max_diff`` is the largest
    difference of its :data:`COMPARED` outputs to the eager step's (a graph that differs is not timed silently)."""
    from epfv2_zoo.bench.decoder_step import full_cache_state
    from epfv2_zoo.bench.latency import frame_inputs
    from epfv2_zoo.export.check import ort_session
    from epfv2_zoo.export.onnx_export import DEFAULT_OPSET

    rig, clip, images, pose = frame_inputs(model, views, height, width)
    wrapper = DecoderStepExport(model, rig).eval()
    with torch.no_grad():  # not inference mode: the exporter traces these tensors
        state = full_cache_state(model, clip)
        features = model.encode(images[:, None])
        want, _ = model.forward_step(images, clip.rig, pose, state, features=features)
        flat = [*features, *wrapper.flat_inputs(images, pose, clip.rig, None, wrapper.state_to_tensors(state))]
        names = ["features", "pos", *wrapper.input_names]
        with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the tracer's and the legacy exporter's, as in export_onnx
            path = Path(tmp) / "decoder_step.onnx"
            torch.onnx.export(wrapper, tuple(flat), str(path), dynamo=False, opset_version=DEFAULT_OPSET,
                              input_names=names, output_names=wrapper.output_names, do_constant_folding=True)
            session = ort_session(path, threads=threads, spinning=False)  # holds the graph in memory
    taken = {i.name for i in session.get_inputs()}
    if "images" in taken:  # the backbone is in the graph: it would time the whole frame, not the step
        raise RuntimeError("the exported decoder step reads the images: model.encode was not replaced while tracing")
    feeds = {n: x.numpy() for n, x in zip(names, flat) if n in taken}
    got = dict(zip(wrapper.output_names, session.run(None, feeds)))
    diff = max(float(abs(got[k] - getattr(want, k)[:, 0].numpy()).max()) for k in COMPARED if k in got)
    return (lambda: session.run(None, feeds)), diff
