"""int8 against float32 onnxruntime, side by side in one run: per-frame latency (1 and 2 threads) of the stream-mode
graph per model, and the accuracy change of the bundled weights on the synthetic test split; beside them the split
deployment with only the backbone in int8 (``--mode encoder --quantize int8`` beside the float ``--mode decoder``).

Latency: ``OnnxTracker.step`` (the torch-free runtime, so its small overhead is included) on fixed random frames,
median of ``repeats`` after ``warmup`` steps, per model and thread count; models with random weights at the paper's
input (latency does not depend on the weights). Accuracy: the bundled ``epfv2-small.synth`` (or ``--model``)
streamed through every test sequence of its recipe, float32 and int8, scored with the benchmark metrics, and the max
abs difference of the int8 joints to the float32 ones. The CPU line (:func:`epfv2_zoo.bench.cpu.describe`) is printed
with the rows: int8 is fast only with VNNI / AMX, and the goals are ratios within one run.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from epfv2_zoo.bench.progress import progress_log
from epfv2_zoo.export.quantize import DEFAULT_KEEP_FLOAT

#: The weights whose accuracy change is measured by default (``--model``): trained on the synthetic rig.
BUNDLED = "epfv2-small.synth"


@dataclass
class LatencyRow:
    model: str
    threads: int
    fp32_ms: float
    int8_ms: float
    split_ms: float | None = None  # int8 encoder beside the float32 decoder, through OnnxTracker(decoder, encoder=)

    @property
    def speedup(self) -> float:
        return self.fp32_ms / self.int8_ms


@dataclass
class QuantizationReport:
    cpu: str
    latency: list[LatencyRow] = field(default_factory=list)
    #: "fp32" / "int8" / "split" (int8 encoder, float32 decoder) -> metrics (cm)
    accuracy: dict[str, dict[str, float]] = field(default_factory=dict)
    max_abs_diff_m: float = float("nan")
    split_max_abs_diff_m: float = float("nan")
    keep_float: tuple[str, ...] = DEFAULT_KEEP_FLOAT
    weights: str = BUNDLED  # those of the accuracy rows
    #: ``OnnxTracker.step`` against the bare ``InferenceSession.run`` on prepared feeds (those weights in fp32, 1
    #: thread): what the torch-free runtime adds per frame (input checks, state feed-back).
    runtime_ms: float = float("nan")
    session_ms: float = float("nan")

    def table(self) -> str:
        lines = [self.cpu, "", "Per-frame latency, stream mode, batch 1, onnxruntime (median):",
                 f"{'model':<14}{'threads':>8}{'fp32 ms':>10}{'int8 ms':>10}{'int8 speed-up':>15}"
                 f"{'split ms':>10}{'split speed-up':>16}"]
        lines += [f"{r.model:<14}{r.threads:>8}{r.fp32_ms:>10.1f}{r.int8_ms:>10.1f}{r.speedup:>14.2f}x"
                  + ("" if r.split_ms is None else f"{r.split_ms:>10.1f}{r.fp32_ms / r.split_ms:>15.2f}x")
                  for r in self.latency]
        if any(r.split_ms is not None for r in self.latency):
            lines.append("(split: the int8 encoder beside the float32 decoder, OnnxTracker(decoder, encoder=...))")
        if self.accuracy:
            keys = ["mpjpe", "mpjve", "pa_mpjpe"] + sorted(k for k in self.accuracy["fp32"] if k.startswith("mpjpe/"))
            lines += ["", f"Accuracy of {self.weights} on its synthetic test split, streamed (cm; "
                          f"kept float32: {', '.join(self.keep_float) or 'nothing'}; split: int8 encoder only):",
                      f"{'':<13}" + "".join(f"{k.replace('mpjpe/', ''):>11}" for k in keys)]
            for name, values in self.accuracy.items():
                lines.append(f"{name:<13}" + "".join(f"{values[k]:>11.2f}" for k in keys))
            for name in self.accuracy:
                if name != "fp32":
                    lines.append(f"{name + ' change':<13}" + "".join(
                        f"{self.accuracy[name][k] - self.accuracy['fp32'][k]:>+11.2f}" for k in keys))
            lines.append(f"max abs difference of the int8 joints to the fp32 ones: {100 * self.max_abs_diff_m:.2f} cm"
                         + ("" if self.split_max_abs_diff_m != self.split_max_abs_diff_m else
                            f" (split: {100 * self.split_max_abs_diff_m:.2f} cm)"))
        if self.runtime_ms == self.runtime_ms:
            lines += ["", f"torch-free runtime, {self.weights} fp32, 1 thread: OnnxTracker.step {self.runtime_ms:.2f} ms, "
                          f"bare InferenceSession.run {self.session_ms:.2f} ms: overhead "
                          f"{self.runtime_ms - self.session_ms:.2f} ms per frame"]
        return "\n".join(lines)


def _int8_pair(model, folder: Path, keep_float, calibration_sequences: int) -> tuple[Path, Path]:
    from epfv2_zoo.export.onnx_export import export_onnx
    from epfv2_zoo.export.quantize import calibration_feeds, quantize_export, synthetic_calibration

    fp32 = export_onnx(model, folder / f"{model.cfg.name}_fp32.onnx", "stream").path
    feeds = calibration_feeds(fp32, synthetic_calibration(model, sequences=calibration_sequences))
    int8 = quantize_export(fp32, folder / f"{model.cfg.name}_int8.onnx", feeds, keep_float=keep_float).path
    return fp32, int8


def _split_int8(model, folder: Path, calibration_sequences: int) -> tuple[Path, Path]:
    """``(decoder, int8 encoder)``: the split export with only the backbone quantised."""
    from epfv2_zoo.export.onnx_export import export_onnx
    from epfv2_zoo.export.quantize import calibration_feeds, quantize_export, synthetic_calibration

    name = model.cfg.name
    encoder = export_onnx(model, folder / f"{name}_encoder.onnx", "encoder").path
    decoder = export_onnx(model, folder / f"{name}_decoder.onnx", "decoder").path
    feeds = calibration_feeds(encoder, synthetic_calibration(model, sequences=calibration_sequences))
    return decoder, quantize_export(encoder, folder / f"{name}_encoder_int8.onnx", feeds).path


def step_latency_ms(path: Path, threads: int, warmup: int = 3, repeats: int = 10,
                    encoder: Path | None = None) -> float:
    """Median ``OnnxTracker.step`` time (ms) on fixed random frames (``encoder``: ``path`` is a split export's
    decoder and this its encoder)."""
    from epfv2_zoo.runtime import OnnxTracker

    tracker = OnnxTracker(path, threads=threads, encoder=encoder)
    images = np.random.default_rng(0).random(tracker.image_shape, dtype=np.float32)
    pose = np.eye(4, dtype=np.float32)
    for _ in range(warmup):
        tracker.step(images, pose)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        tracker.step(images, pose)
        times.append(time.perf_counter() - start)
    return 1000.0 * float(np.median(times))


def session_latency_ms(path: Path, threads: int = 1, warmup: int = 3, repeats: int = 20) -> float:
    """Median bare ``InferenceSession.run`` time (ms) on feeds prepared once (the floor of a runtime step)."""
    from epfv2_zoo.runtime import OnnxTracker

    tracker = OnnxTracker(path, threads=threads)
    images = np.random.default_rng(0).random(tracker.image_shape, dtype=np.float32)
    feed = {"images": images, "world_from_headset": np.eye(4, dtype=np.float32)[None], **tracker.rig,
            **tracker.state}
    names = tracker.output_names
    for _ in range(warmup):
        tracker.session.run(names, feed)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        tracker.session.run(names, feed)
        times.append(time.perf_counter() - start)
    return 1000.0 * float(np.median(times))


def streamed_metrics(path: Path, data_cfg: Any, skeleton: Any,
                     encoder: Path | None = None) -> tuple[dict[str, float], np.ndarray]:
    """Benchmark metrics (cm) of an exported stream model over every test sequence, and its joints ``(N, J, 3)``.
    ``encoder``: ``path`` is the decoder of a split export and this its encoder (``OnnxTracker``'s ``encoder=``)."""
    import torch

    from epfv2_zoo.data.synthetic import SyntheticEgoDataset
    from epfv2_zoo.metrics import PoseMetrics
    from epfv2_zoo.runtime import OnnxTracker

    tracker = OnnxTracker(path, encoder=encoder)
    metrics = PoseMetrics.from_skeleton(skeleton, units="cm", pa_mpjpe=True)
    test = SyntheticEgoDataset(data_cfg, "test")
    joints = []
    for i in range(data_cfg.test_sequences):
        seq = test.sequence(i)
        tracker.reset()
        pred = np.stack([tracker.step(seq.images[0, t].numpy(), seq.world_from_headset[0, t].numpy()).joints_headset[0]
                         for t in range(seq.num_frames)])
        joints.append(pred)
        metrics.update(torch.from_numpy(pred)[None], seq.joints_headset, seq.joint_valid, seq.frame_valid)
    return {k: float(v) for k, v in metrics.compute().items()}, np.concatenate(joints)


def run(models: tuple[str, ...] = ("epfv2-mnv4s", "epfv2-r18"), threads: tuple[int, ...] = (1, 2),
        keep_float: tuple[str, ...] = DEFAULT_KEEP_FLOAT, calibration_sequences: int = 4,
        accuracy: bool = True, log=print, weights: str = BUNDLED) -> QuantizationReport:
    """Measure every row (module docstring) and return the report; the accuracy rows are ``weights``' (trained on
    the synthetic rig)."""
    import torch

    from epfv2_zoo.bench.cpu import describe
    from epfv2_zoo.evaluation.synthetic import synthetic_config_of_recipe
    from epfv2_zoo.hub import load
    from epfv2_zoo.models.registry import create_model

    report = QuantizationReport(cpu=describe(), keep_float=tuple(keep_float), weights=weights)
    before = torch.get_num_threads()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name in models:
            log(f"[quantization] {name}: export, calibrate, quantise ...")
            torch.manual_seed(0)
            model = create_model(name).eval()
            fp32, int8 = _int8_pair(model, folder, keep_float, calibration_sequences)
            decoder, encoder = _split_int8(model, folder, calibration_sequences)
            for n in threads:
                report.latency.append(LatencyRow(name, n, step_latency_ms(fp32, n), step_latency_ms(int8, n),
                                                 step_latency_ms(decoder, n, encoder=encoder)))
        if accuracy:
            log(f"[quantization] {weights}: accuracy on its synthetic test split ...")
            model = load(weights)
            fp32, int8 = _int8_pair(model, folder, keep_float, calibration_sequences)
            data_cfg, _ = synthetic_config_of_recipe(model.hub_info.config.training.recipe)
            ref, ref_joints = streamed_metrics(fp32, data_cfg, model.skeleton)
            q, q_joints = streamed_metrics(int8, data_cfg, model.skeleton)
            decoder, encoder = _split_int8(model, folder, calibration_sequences)
            split, split_joints = streamed_metrics(decoder, data_cfg, model.skeleton, encoder=encoder)
            report.accuracy = {"fp32": ref, "int8": q, "split": split}
            report.max_abs_diff_m = float(np.abs(q_joints - ref_joints).max())
            report.split_max_abs_diff_m = float(np.abs(split_joints - ref_joints).max())
            report.runtime_ms = step_latency_ms(fp32, 1, repeats=20)
            report.session_ms = session_latency_ms(fp32, 1)
    torch.set_num_threads(before)
    return report


HELP = ("int8 against float32 onnxruntime on the CPU: per-frame latency (1 and 2 threads) and the accuracy change of "
        "weights trained on the synthetic rig (no --device: int8 onnxruntime runs on the CPU).")

#: The flags shared with every command (added by ``epfv2 bench``).
GRAMMAR = {"model": f"the weights whose accuracy change is measured, trained on the synthetic rig (default {BUNDLED})",
           "quiet": "no progress lines on stderr (the report is printed all the same)"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--models", nargs="+", default=["epfv2-mnv4s", "epfv2-r18"],
                        help="architectures whose latency is measured (random weights, their input size)")
    parser.add_argument("--threads", nargs="+", type=int, default=[1, 2], help="onnxruntime thread counts")
    parser.add_argument("--keep-float", nargs="*", default=list(DEFAULT_KEEP_FLOAT),
                        help="op types or node names kept float32 (default: MatMul, see the module docstring)")
    parser.add_argument("--no-accuracy", action="store_true", help="skip the accuracy rows of --model")
    parser.add_argument("--out", default=None, help="also write the report as JSON")


def run_cli(args: argparse.Namespace) -> int:
    from epfv2_zoo.models.registry import list_models

    unknown = [m for m in args.models if m not in list_models()]
    if unknown:
        raise ValueError(f"unknown architectures {unknown}; known: {', '.join(list_models())}")
    report = run(tuple(args.models), tuple(args.threads), tuple(args.keep_float), accuracy=not args.no_accuracy,
                 log=progress_log(args.quiet), weights=args.model or BUNDLED)
    print(report.table())
    if args.out:
        import dataclasses

        Path(args.out).write_text(json.dumps(dataclasses.asdict(report), indent=2) + "\n")
    return 0
