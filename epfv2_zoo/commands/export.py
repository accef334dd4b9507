"""``epfv2 export --model NAME --out model.onnx --mode clip|stream|encoder|decoder``: ONNX export plus a check.

``--model`` goes to :func:`epfv2_zoo.load` (a registered name with published weights, a Hub id or a local
folder; the old positional spelling still works, with a notice). ``--random-weights`` builds the registered
architecture with random weights instead (for trying the export or timing it); then ``--views / --image-size`` may
change the input contract. With trained weights
they must match the model's config. The graph carries the camera models of the model's own rig (``model.default_rig``:
the weights' ``rig.json``, or the preset's rig with ``--random-weights``); ``--rig FILE`` bakes in another rig's. After writing the file the command compares onnxruntime with the eager model (random inputs and
a synthetic sequence; in stream mode a sequence longer than the temporal window with the state fed back) and
prints the max abs differences; the exit status is 1 when they exceed ``--tolerance``. ``--mode encoder`` and
``--mode decoder`` write the two halves of the stream step (:mod:`epfv2_zoo.export.split`): run both with
``OnnxTracker(DECODER, encoder=ENCODER)``, or the encoder elsewhere and ``step(features=...)``.

``--device`` (:mod:`epfv2_zoo.commands.device`; ``auto`` by default, the GPU when there is one) is where the eager
model is loaded, traced and the check's reference computed; onnxruntime runs on its CPU provider. The trace and the
check turn TF32 off while they run and compare on the CPU (:mod:`epfv2_zoo.export.device`), so that a difference
above ``--tolerance`` means the graph and not GPU arithmetic (TF32 convolutions alone exceed 1e-4); the written graph
is the same whatever the device (its weights are copied out). A device this machine lacks is one line, exit status 2,
before anything is read or written. The check's frames and, with ``--quantize int8``, the calibration frames show a
progress bar on stderr; ``--quiet`` leaves the bars out (the report is printed all the same).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from epfv2_zoo.commands.device import add_device, resolve_device
from epfv2_zoo.commands.flags import add_image_size, add_model, add_quiet, image_size, require_model
from epfv2_zoo.export import MODES

#: What ``--model`` takes.
WEIGHTS = "a registered name, hf-hub:org/repo[@rev] or a local repo folder (with --random-weights: an architecture)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_model(parser, help=f"the weights to export: {WEIGHTS}", old_positional="NAME_OR_PATH")
    parser.add_argument("--out", required=True, help="the .onnx file to write")
    parser.add_argument("--mode", choices=MODES, default="clip",
                        help="clip: (B, T, V, C, H, W) clips; stream: one frame + explicit KV-cache state; encoder / "
                             "decoder: the stream step split at the backbone's features, two files for a backbone "
                             "that runs elsewhere (default clip)")
    parser.add_argument("--views", type=int, default=None, help="number of views V (default: the model's)")
    add_image_size(parser, help="input image size in pixels, height and width (default: the model's)",
                   old_height_width=True)
    parser.add_argument("--frames", type=int, default=None, help="clip length T (clip mode; default: the window)")
    parser.add_argument("--opset", type=int, default=17, help="ONNX opset (default 17)")
    parser.add_argument("--rig", default=None, help="rig file (.json/.yaml) whose camera models are baked in")
    parser.add_argument("--random-weights", action="store_true",
                        help="build the registered architecture with random weights (no download)")
    parser.add_argument("--no-check", action="store_true", help="skip the onnxruntime comparison")
    parser.add_argument("--tolerance", type=float, default=1e-4,
                        help="max abs difference allowed between onnxruntime and eager torch, in the outputs' units "
                             "(m for joints; default 1e-4)")
    parser.add_argument("--quantize", choices=("int8",), default=None,
                        help="also write <out>_int8.onnx: onnxruntime static QDQ quantisation (per-channel int8 "
                             "weights), calibrated on frames of the model's own rig")
    parser.add_argument("--calibration-data", default=None,
                        help="--quantize: calibrate on your recording (a frame folder as `epfv2 track` reads it, with "
                             "rig.json beside it or --rig, and poses.json inside) instead of synthetic frames")
    parser.add_argument("--keep-float", nargs="*", default=None,
                        help="--quantize: op types or node names kept float32 (default: MatMul, where the graph has "
                             "any)")
    add_device(parser, help="where the eager model is loaded, traced and checked: auto (default: the first CUDA GPU "
                            "when there is one, else the CPU), cpu, cuda or cuda:N; onnxruntime checks on the CPU, TF32 "
                            "is off meanwhile, and the graph written is the same on every device")
    add_quiet(parser, help="no progress bars on stderr (the check's frames, the int8 calibration); the report is "
                           "printed all the same")


def _overrides(args: argparse.Namespace) -> dict:
    from epfv2_zoo.models.registry import get_config

    cfg = get_config(args.model)
    out: dict = {}
    if args.views is not None and args.views != cfg.num_views:
        out["num_views"] = args.views
    size = image_size(args, cfg.image_size)
    if size != tuple(cfg.image_size):
        out.update(image_size=size)
    return out


def _load_model(args: argparse.Namespace, device):
    """The model to export, on ``device``."""
    if args.random_weights:
        from epfv2_zoo.models.registry import create_model

        import torch

        print(f"WARNING: {args.model}: random weights (--random-weights); the exported model is untrained",
              file=sys.stderr)
        torch.manual_seed(0)  # the same weights on every call: an --mode encoder and a --mode decoder file pair up
        return create_model(args.model, **_overrides(args)).to(device)  # built on the CPU: the same on every device
    try:
        from epfv2_zoo.hub.load import load
    except ImportError:  # the Hub layer is not installed in this build
        raise ValueError(f"cannot load weights for {args.model!r} (epfv2_zoo.hub is not available); pass "
                         "--random-weights to export the architecture with random weights") from None
    return load(args.model, map_location=device)


def run(args: argparse.Namespace) -> int:
    from epfv2_zoo.export.check import check_export
    from epfv2_zoo.export.onnx_export import export_onnx
    from epfv2_zoo.geometry.rig import Rig

    require_model(args, WEIGHTS)
    device = resolve_device(args.device)  # a device this machine lacks: one line, before anything is read
    if args.quantize:
        from epfv2_zoo.export.quantize import check_quantizable

        check_quantizable(args.mode)  # before the export, not after it
    model = _load_model(args, device).float().eval()
    rig = Rig.load(args.rig) if args.rig else None
    height, width = args.image_size or (None, None)
    exported = export_onnx(model, args.out, args.mode, views=args.views, height=height, width=width,
                           frames=args.frames, opset=args.opset, rig=rig)
    print(f"wrote {exported.path} ({exported.mode} mode, opset {exported.opset}): {exported.views} views of "
          f"{exported.height}x{exported.width}" + (f", {exported.frames} frames" if exported.mode == "clip" else "")
          + ("" if exported.mode == "encoder" else f"; camera models per view {list(exported.view_models)}")
          + f"; dynamic batch; traced on {device}")
    print("  inputs:  " + ", ".join(exported.input_names))
    print("  outputs: " + ", ".join(exported.output_names))
    passed = True
    if not args.no_check:
        report = check_export(model, exported, tolerance=args.tolerance, progress=not args.quiet)
        print(report.summary())
        passed = report.passed
    if args.quantize:
        print(f"wrote {_quantize(model, exported, args)}")
    return 0 if passed else 1


def _calibration_sequences(model, args: argparse.Namespace):
    """Calibration ``(images, poses)`` sequences: the user's recording, else synthetic frames of the model's rig."""
    from epfv2_zoo.export.quantize import synthetic_calibration

    if args.calibration_data is None:
        return synthetic_calibration(model)
    import numpy as np

    from epfv2_zoo.tracking import open_recording
    from epfv2_zoo.tracking.run import model_rig, read_frame

    folder = Path(args.calibration_data)
    rig_file = args.rig or folder.parent / "rig.json"
    recording = open_recording(folder, rig_file, folder / "poses.json")
    plans, _ = model_rig(model, recording)
    frames = min(recording.num_frames, 64)
    images = np.stack([read_frame(recording, t, plans).numpy() for t in range(frames)])
    return [(images, recording.world_from_headset[:frames].numpy())]


def _quantize(model, exported, args: argparse.Namespace) -> Path:
    from epfv2_zoo.export.quantize import calibration_feeds, quantize_export

    out = exported.path.with_name(exported.path.stem + "_int8.onnx")
    feeds = calibration_feeds(exported.path, _calibration_sequences(model, args), progress=not args.quiet)
    keep = None if args.keep_float is None else tuple(args.keep_float)
    return quantize_export(exported.path, out, feeds, keep_float=keep, progress=not args.quiet).path
