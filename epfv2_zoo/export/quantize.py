"""int8 onnxruntime models: static QDQ quantisation of an exported graph, calibrated on frames of the model's own rig.

:func:`quantize_export` runs onnxruntime's ``quant_pre_process`` and ``quantize_static`` (QDQ format, per-channel
int8 weights, uint8 activations) on a float32 file written by :func:`~epfv2_zoo.export.onnx_export.export_onnx`.
Calibration feeds are the graph's real inputs on real frames (:func:`calibration_feeds`): in stream mode the
float32 graph is stepped through each calibration sequence with its state fed back, so the KV-cache inputs are
calibrated on the values they take in use. Only the matrix products (``Conv``, ``MatMul``, ``Gemm``: where the
FLOPs are) are quantised, and the activations and residual Adds between the backbone's convolutions (so no
float conversion sits between two int8 convolutions); ``keep_float`` names nodes (or op types) kept in float32
where a layer loses accuracy.
The int8 file keeps the float file's ``epfv2.*`` metadata, so :class:`epfv2_zoo.runtime.OnnxTracker` runs it alike.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from epfv2_zoo.errors import require

#: The op types quantised (the compute); everything else stays float32, except BETWEEN_CONVOLUTIONS.
QUANTIZED_OPS = ("Conv", "MatMul", "Gemm")
#: Also quantised where every input comes from a convolution or from another such node (:func:`between_convolutions`):
#: a float activation or residual Add there puts a DequantizeLinear before it and a QuantizeLinear after it, and
#: those 61 conversions took a quarter of the int8 MobileNetV4-S encoder's time (docs/results/quantization.md).
#: Quantised, onnxruntime folds the Relu into the QLinearConv and runs the Add as QLinearAdd. An Add fed by a float
#: MatMul (the decoder's residual stream, a ViT backbone's blocks) stays float32.
BETWEEN_CONVOLUTIONS = ("Relu", "Clip", "Add", "MaxPool")
#: Kept float32 by default: the decoder's MatMuls (attention and its projections over a handful of tokens) cost the
#: bundled model 2.6 cm MPJPE when quantised (10.94 against 8.29 cm, `epfv2 bench quantization --keep-float`); with
#: them in float32 the change is under 0.1 cm, and the backbone's convolutions, where the FLOPs are, are int8.
DEFAULT_KEEP_FLOAT: tuple[str, ...] = ("MatMul",)


@dataclass
class QuantizedModel:
    """What :func:`quantize_export` wrote."""

    path: Path
    source: Path
    calibration_feeds: int
    kept_float: tuple[str, ...]


def calibration_feeds(fp32_path: str | Path, sequences: Iterable[tuple[np.ndarray, np.ndarray]],
                      max_feeds: int = 64, progress: bool = False) -> list[dict[str, np.ndarray]]:
    """Graph input dicts for calibration: ``sequences`` of ``(images (T, V, C, H, W), world_from_headset (T, 4,
    4))``; a stream-mode graph is stepped through each (state fed back), a clip-mode graph gets each clip whole, an
    encoder graph each frame.
    At most ``max_feeds`` dicts; ``progress``: a progress bar (tqdm, on stderr) over them."""
    from tqdm.auto import tqdm

    with tqdm(total=max_feeds, desc="int8 calibration frames", unit="feed", leave=False,
              disable=not progress) as bar:
        feeds = _calibration_feeds(fp32_path, sequences, max_feeds, bar.update)
    return feeds


def _calibration_feeds(fp32_path: str | Path, sequences: Iterable[tuple[np.ndarray, np.ndarray]], max_feeds: int,
                       tick) -> list[dict[str, np.ndarray]]:
    from epfv2_zoo.runtime import OnnxTracker

    ort = require("onnxruntime")

    session = ort.InferenceSession(str(fp32_path), providers=["CPUExecutionProvider"])
    meta = dict(session.get_modelmeta().custom_metadata_map)
    feeds: list[dict[str, np.ndarray]] = []
    mode = meta.get("epfv2.mode")
    check_quantizable(mode)
    if mode == "encoder":
        from epfv2_zoo.runtime import check_images

        shape = (1, *(int(d) for d in session.get_inputs()[0].shape[1:]))
        for images, _ in sequences:
            for t in range(images.shape[0]):
                feeds.append({"images": check_images(images[t], shape)})
                tick(1)
                if len(feeds) >= max_feeds:
                    return feeds
        return feeds
    if mode == "stream":
        tracker = OnnxTracker(fp32_path)
        for images, poses in sequences:
            tracker.reset()
            for t in range(images.shape[0]):
                feed = {"images": images[t][None].astype(np.float32), **tracker.rig, **tracker.state}
                if tracker.needs_pose:
                    feed["world_from_headset"] = poses[t][None].astype(np.float32)
                feeds.append({k: np.array(v, copy=True) for k, v in feed.items()})
                tracker.step(images[t], poses[t])
                tick(1)
                if len(feeds) >= max_feeds:
                    return feeds
        return feeds
    rig = {k: np.asarray(v, np.float32) for k, v in json.loads(meta["epfv2.rig"]).items()}
    frames = int(meta["epfv2.frames"])
    names = {i.name for i in session.get_inputs()}
    for images, poses in sequences:
        for start in range(0, images.shape[0] - frames + 1, frames):
            feed = {"images": images[None, start:start + frames].astype(np.float32), **rig}
            if "world_from_headset" in names:
                feed["world_from_headset"] = poses[None, start:start + frames].astype(np.float32)
            feeds.append(feed)
            tick(1)
            if len(feeds) >= max_feeds:
                return feeds
    return feeds


def between_convolutions(graph, excluded: Iterable[str] = ()) -> set[str]:
    """Names of the :data:`BETWEEN_CONVOLUTIONS` nodes of ``graph`` (an ONNX ``GraphProto``, topologically sorted)
    whose every data input (initializers and constants aside) is the output of a quantised ``Conv`` or of another
    such node, following ``Identity`` nodes; nodes named in ``excluded`` are neither chosen nor passed through."""
    excluded = set(excluded)
    constants = {i.name for i in graph.initializer}
    constants |= {out for n in graph.node if n.op_type == "Constant" for out in n.output}
    int8: set[str] = set()  # tensors that would be int8 in the quantised graph
    chosen: set[str] = set()
    for node in graph.node:
        data = [i for i in node.input if i and i not in constants]
        if node.name in excluded:
            continue
        if node.op_type == "Conv" or (node.op_type == "Identity" and data and data[0] in int8):
            int8.update(node.output)
        elif node.op_type in BETWEEN_CONVOLUTIONS and data and all(i in int8 for i in data):
            chosen.add(node.name)
            int8.update(node.output)
    return chosen


class _Reader:
    """onnxruntime's ``CalibrationDataReader`` protocol over a list of feeds (an iterable: a progress bar's)."""

    def __init__(self, feeds: Iterable[dict[str, np.ndarray]]) -> None:
        self._feeds: Iterator[dict[str, np.ndarray]] = iter(feeds)

    def get_next(self) -> dict[str, np.ndarray] | None:
        return next(self._feeds, None)


def check_quantizable(mode: str | None) -> None:
    """``ValueError`` for a graph that is not quantised: the decoder half of a split export."""
    if mode == "decoder":
        raise ValueError("the decoder step of a split export is not quantised: it is a few MFLOPs of one-token "
                         "products whose time is op dispatch (docs/results/decoder_step.md), and int8 would add "
                         "quantise/dequantise pairs to it. Quantise the encoder (--mode encoder --quantize int8)")


def quantize_export(fp32_path: str | Path, out_path: str | Path, feeds: Sequence[dict[str, np.ndarray]], *,
                    per_channel: bool = True, keep_float: Sequence[str] | None = None,
                    progress: bool = False) -> QuantizedModel:
    """Write the int8 (QDQ) version of ``fp32_path`` to ``out_path`` (module docstring).

    Args:
        fp32_path: a float32 export (clip, stream or encoder mode).
        out_path: the ``.onnx`` file to write.
        feeds: calibration input dicts (:func:`calibration_feeds`); at least one.
        per_channel: per-output-channel weight scales (recommended for convolutions).
        keep_float: node names or op types to leave in float32 (default: those of :data:`DEFAULT_KEEP_FLOAT` the
            graph has, e.g. none in a convolutional encoder graph, a ViT encoder's MatMuls; () for none).
        progress: a progress bar (tqdm, on stderr) over the feeds as the calibration runs them.
    """
    from tqdm.auto import tqdm

    onnx = require("onnx")
    require("onnxruntime")  # its quantisation tools, imported below
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    if not feeds:
        raise ValueError("quantisation needs calibration frames: none were given")
    fp32_path, out_path = Path(fp32_path), Path(out_path)
    source = onnx.load(str(fp32_path))
    check_quantizable({p.key: p.value for p in source.metadata_props}.get("epfv2.mode"))
    node_names = {n.name for n in source.graph.node}
    op_types = {n.op_type for n in source.graph.node}
    if keep_float is None:
        keep_float = tuple(k for k in DEFAULT_KEEP_FLOAT if k in op_types)
    unknown = [k for k in keep_float if k not in node_names and k not in op_types]
    if unknown:
        raise ValueError(f"keep_float names no node or op type of {fp32_path.name}: {unknown}")
    with tempfile.TemporaryDirectory() as tmp:
        pre = Path(tmp) / "preprocessed.onnx"
        quant_pre_process(str(fp32_path), str(pre), skip_symbolic_shape=True)
        # The nodes to leave float are named in the graph quantize_static reads (preprocessing keeps the names of the
        # nodes it keeps, but a node it made would otherwise be missed).
        graph = onnx.load(str(pre)).graph
        exclude = [n.name for n in graph.node if n.name in keep_float or n.op_type in keep_float]
        between = between_convolutions(graph, exclude)
        exclude += [n.name for n in graph.node if n.op_type in BETWEEN_CONVOLUTIONS and n.name not in between]
        with tqdm(feeds, desc="int8 calibration", unit="feed", leave=False, disable=not progress) as feeding:
            quantize_static(str(pre), str(out_path), _Reader(feeding), quant_format=QuantFormat.QDQ,
                            per_channel=per_channel, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                            op_types_to_quantize=[*QUANTIZED_OPS, *BETWEEN_CONVOLUTIONS], nodes_to_exclude=exclude,
                            calibrate_method=CalibrationMethod.MinMax)
    quantized = onnx.load(str(out_path))
    del quantized.metadata_props[:]
    for prop in source.metadata_props:
        entry = quantized.metadata_props.add()
        entry.key, entry.value = prop.key, prop.value
    entry = quantized.metadata_props.add()
    entry.key = "epfv2.quantization"
    entry.value = json.dumps({"format": "QDQ", "weights": "int8 per-channel" if per_channel else "int8",
                              "activations": "uint8", "ops": list(QUANTIZED_OPS),
                              "backbone_ops": list(BETWEEN_CONVOLUTIONS), "kept_float": list(keep_float),
                              "calibration_feeds": len(feeds), "source": fp32_path.name})
    onnx.save(quantized, str(out_path))
    return QuantizedModel(path=out_path, source=fp32_path, calibration_feeds=len(feeds),
                          kept_float=tuple(keep_float))


def synthetic_calibration(model, sequences: int = 4, frames: int | None = None,
                          split: str = "val") -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """``(images (T, V, C, H, W), poses (T, 4, 4))`` numpy pairs of synthetic sequences seen through
    ``model.default_rig`` (a synthetic rig, or a subset of its cameras) at the model's input size: the calibration
    default (the validation split, never the test split)."""
    from epfv2_zoo.data.synthetic import SyntheticEgoDataset
    from epfv2_zoo.data.synthetic.dataset import single_split_config
    from epfv2_zoo.geometry.named_rigs import RIG_NAMES

    rig = model.default_rig
    if rig is None or rig.name not in RIG_NAMES:
        raise ValueError(f"model {model.cfg.name!r} has no synthetic rig to calibrate on (rig "
                         f"{getattr(rig, 'name', None)!r}): pass calibration frames of your headset "
                         "(--calibration-data DIR)")
    frames = frames or 2 * model.cfg.decoder.window
    data = SyntheticEgoDataset(single_split_config(split, sequences, frames, tuple(model.cfg.image_size),
                                                   rig.name, channels=model.cfg.backbone.in_chans), split)
    views = [data.rig.camera_names.index(name) for name in rig.camera_names]
    for i in range(sequences):
        seq = data.sequence(i)
        yield seq.images[0][:, views].numpy(), seq.world_from_headset[0].numpy()
