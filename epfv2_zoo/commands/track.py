"""``epfv2 track RECORDING --rig rig.json --poses poses.json``: run a model on your own recording.

Reads a folder of frames (the zoo's frame layout ``<frame>_cam{k}.jpg``, or EgoBody3M's ``frameNNNN_cam{k}.jpg`` +
``frameNNNN.json`` with ``--layout egobody3m``), the rig file (cameras at the recording's native image sizes) and a
headset-poses file (formats: :mod:`epfv2_zoo.tracking.poses`; JSON or CSV by frame, or a timestamped CSV as an AR
runtime exports). Everything is checked before any work (:mod:`epfv2_zoo.tracking.recording`). Then every frame is
resized to the model's input size (the rig adjusted exactly), streamed through ``model.stream(rig)`` with a progress
bar, and the predictions are written (:mod:`epfv2_zoo.tracking.output`; ``.npz`` and, with ``--json``, JSON).
``--viz DIR`` adds an overlay GIF (``--video mp4`` needs ffmpeg) and a 3D plot of the trajectory; ``--rerun out.rrd``
a Rerun recording of every frame (:mod:`epfv2_zoo.viz.rerun_log`). ``--onnx FILE`` runs an exported file of the
``--model``'s weights (``epfv2 export --mode stream``, or ``--mode decoder`` with ``--encoder FILE``) in the torch-free
runtime instead, to check a deployed graph on your recording. ``--device`` (:mod:`epfv2_zoo.commands.device`) is
where the torch tracker runs; the torch-free runtime runs onnxruntime on the CPU.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from epfv2_zoo.commands.device import DEVICE_HELP, add_device, resolve_device
from epfv2_zoo.commands.flags import DEFAULT_WEIGHTS, add_model, add_quiet


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", type=Path, help="folder of the recording's frames")
    parser.add_argument("--rig", required=True,
                        help="rig file (.json / .yaml) of the headset, cameras at the recording's native image sizes "
                             "(pixels), extrinsics in metres")
    parser.add_argument("--poses", default=None,
                        help="headset poses (.json / .csv, world_from_headset in metres); optional for "
                             "--layout egobody3m (then the frame JSONs' poses)")
    add_model(parser, default=DEFAULT_WEIGHTS,
              help=f"the weights to run: a weight name, hf-hub:org/repo[@rev] or a repo folder (default "
                   f"{DEFAULT_WEIGHTS})")
    parser.add_argument("--out", type=Path, default=None,
                        help="predictions file (.npz; default <recording>/predictions.npz)")
    parser.add_argument("--json", type=Path, default=None, help="also write the predictions as JSON here")
    parser.add_argument("--layout", choices=("frames", "egobody3m"), default="frames",
                        help="folder layout (default frames: <frame>_cam{k}.jpg)")
    parser.add_argument("--pattern", default=None, help="image file names, with {frame} and {view} placeholders")
    parser.add_argument("--pose-frame", choices=("zoo", "openxr"), default="zoo",
                        help="device frame of the poses: zoo (x left, y up, z forward; default) or openxr "
                             "(x right, y up, z back: OpenXR / ARKit / ARCore)")
    parser.add_argument("--frame-timestamps", default=None,
                        help="frame,timestamp CSV (seconds) for a timestamped poses file (default: frame names are "
                             "times)")
    parser.add_argument("--resize-mode", choices=("resize", "pad"), default="resize",
                        help="how each view is fitted to the model's input size: stretch per axis (resize, default) "
                             "or keep the aspect and pad")
    parser.add_argument("--viz", type=Path, default=None, help="also write overlay.gif and trajectory.png here")
    parser.add_argument("--viz-frames", type=int, default=30,
                        help="frames in the overlay, evenly spaced over the recording (default 30)")
    parser.add_argument("--video", choices=("gif", "mp4"), default="gif",
                        help="--viz: overlay format, gif (default) or mp4 (needs ffmpeg)")
    parser.add_argument("--rerun", type=Path, default=None,
                        help="also write a Rerun recording (.rrd): views, 3D body, headset, uncertainty per frame "
                             "(needs rerun-sdk: pip install 'epfv2_zoo[viz]')")
    parser.add_argument("--compile", action="store_true",
                        help="run each frame as one torch.compile graph (inductor; needs a C++ compiler): the first "
                             "frame compiles for about a minute on a CPU, later ones are faster (see "
                             "docs/results/decoder_step.md); for long recordings")
    parser.add_argument("--onnx", type=Path, default=None,
                        help="run this exported file (epfv2 export --model's weights, --mode stream or decoder) with "
                             "the torch-free runtime instead of the torch tracker")
    parser.add_argument("--encoder", type=Path, default=None,
                        help="with a decoder-mode --onnx: its encoder file (--mode encoder, float32 or int8)")
    add_device(parser, help=f"{DEVICE_HELP}; the torch tracker only (--onnx runs on the CPU)")
    add_quiet(parser)


def run(args: argparse.Namespace) -> int:
    from epfv2_zoo.hub import load
    from epfv2_zoo.tracking import open_recording, track, write_visuals
    from epfv2_zoo.tracking.run import model_rig

    out = args.out or args.recording / "predictions.npz"
    if out.suffix != ".npz":
        raise ValueError(f"--out must end in .npz, got {out}")
    if args.json is not None and args.json.suffix != ".json":
        raise ValueError(f"--json must end in .json, got {args.json}")
    if args.viz_frames < 1:
        raise ValueError(f"--viz-frames must be >= 1, got {args.viz_frames}")
    device = resolve_device(args.device)
    if args.rerun is not None:
        from epfv2_zoo.viz.rerun_log import require_rerun

        require_rerun()  # before any work: the one-line install hint
        if args.rerun.suffix != ".rrd":
            raise ValueError(f"--rerun must end in .rrd, got {args.rerun}")
    recording = open_recording(args.recording, args.rig, args.poses, layout=args.layout, pattern=args.pattern,
                               pose_frame=args.pose_frame, frame_timestamps=args.frame_timestamps)
    model = load(args.model, map_location=device if args.onnx is None else "cpu")  # --onnx: weights only compared
    model_rig(model, recording, args.resize_mode)  # the rig must fit the model before any frame is read
    print(f"[track] {recording.num_frames} frames of {recording.rig.num_views} cameras from {recording.folder}; "
          f"model {args.model} ({model.cfg.num_views} views of {model.cfg.image_size[0]}x{model.cfg.image_size[1]})")
    if model.default_rig is not None and recording.rig.name != model.default_rig.name:
        print(f"[track] note: the model was trained on rig {model.default_rig.name!r}, this recording is "
              f"{recording.rig.name!r}; expect a domain gap until it is fine-tuned on this headset")
    output = track(model, recording, model_name=args.model, resize_mode=args.resize_mode, progress=not args.quiet,
                   compile=args.compile, onnx=args.onnx, encoder=args.encoder)
    written = [output.save(out)]
    if args.json is not None:
        written.append(output.save(args.json))
    if args.viz is not None:
        written += write_visuals(model, recording, output, args.viz, frames=args.viz_frames, video=args.video,
                                 resize_mode=args.resize_mode)
    if args.rerun is not None:
        from epfv2_zoo.tracking.run import write_track_rrd

        written.append(write_track_rrd(model, recording, output, args.rerun, resize_mode=args.resize_mode))
    for path in written:
        print(f"[track] wrote {path}")
    return 0
