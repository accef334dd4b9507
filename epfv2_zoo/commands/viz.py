"""``epfv2 viz --predictions PRED.npz --out DIR [--video gif|mp4]``: per-frame summary PNGs and an animation.

The prediction file format is documented in :mod:`epfv2_zoo.viz.io` (``save_predictions`` writes it).
Each selected frame is drawn once with :func:`epfv2_zoo.viz.sequence.summary_panel` (views with 2D
overlays, 3D skeleton, uncertainty ellipses when the file has ``cholesky``) and written as
``DIR/frame_<t>.png``; ``--video gif`` (or ``mp4``, needs ffmpeg) also writes those panels as ``DIR/sequence.gif``
(``.mp4``; ``--gif`` is the old spelling of ``--video gif``, kept with a notice); ``--frame T`` writes
only ``DIR/summary.png`` for frame ``T``. Drawing works from arrays only, so other front ends can build
:class:`~epfv2_zoo.viz.io.Predictions` and call :func:`write_outputs`.

``epfv2 viz --model NAME_OR_PATH --dataset synthetic [--split test] [--frames T] --out DIR [--video gif]``: load
the model with :func:`epfv2_zoo.load` onto ``--device`` (:mod:`epfv2_zoo.commands.device`), render sequence 0 of
the synthetic split at the model's image size (``model.cfg.image_size``) through the model's own rig (``model.default_rig``, which must have that image
size and the model's view count), run one causal batch forward over the ``T`` frames and draw the result
exactly as the prediction-file mode does; the predictions are also saved as ``DIR/predictions.npz``.

Drawing the panels shows a progress bar on stderr (a panel takes a fraction of a second, a sequence several seconds);
``--quiet`` leaves it out and keeps the list of files written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from epfv2_zoo.commands.device import add_device, resolve_device
from epfv2_zoo.commands.flags import add_deprecated, add_quiet, add_split

DATASETS = ("synthetic",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--predictions", type=Path, help="prediction file (.npz, see epfv2_zoo.viz.io)")
    source.add_argument("--model", metavar="NAME",
                        help="the weights to run: a weight name, hf-hub:org/repo[@rev] or a local repo folder")
    parser.add_argument("--dataset", choices=DATASETS, default="synthetic", help="--model: data to run on")
    add_split(parser, default="test",
              help="--model: synthetic split whose sequence 0 is run (train, val, test, shifted, headset_b_*; default "
                   "test)")
    parser.add_argument("--frames", type=int, default=30, help="--model: frames of the sequence (default 30)")
    parser.add_argument("--seed", type=int, default=0, help="--model: synthetic master seed (default 0)")
    add_device(parser)
    parser.add_argument("--out", required=True, type=Path, help="output folder (created)")
    parser.add_argument("--video", choices=("gif", "mp4"), default=None,
                        help="also write the panels as DIR/sequence.gif or .mp4 (mp4 needs ffmpeg)")
    add_deprecated(parser, "--gif", "--video gif", dest="video", nargs=0, const="gif")
    parser.add_argument("--frame", type=int, default=None, help="write only DIR/summary.png of this frame")
    parser.add_argument("--stride", type=int, default=1, help="draw every N-th frame (default 1)")
    parser.add_argument("--max-frames", type=int, default=None, help="draw at most this many frames")
    parser.add_argument("--fps", type=float, default=15.0,
                        help="--video: frames per second (default 15; divide by --stride for the recorded rate)")
    parser.add_argument("--dpi", type=int, default=80, help="resolution of the panels in dots per inch (default 80)")
    parser.add_argument("--rerun", type=Path, default=None,
                        help="also write a Rerun recording (.rrd) of every frame, in the headset frame (needs "
                             "rerun-sdk: pip install 'epfv2_zoo[viz]')")
    add_quiet(parser, help="no progress bar over the panels drawn (the files written are listed all the same)")


def write_outputs(predictions, out_dir: Path, frames: list[int], video: str | None = None, fps: float = 15.0,
                  dpi: int = 80, single: bool = False, progress: bool = False) -> list[Path]:
    """Draw ``frames`` of ``predictions`` into ``out_dir``; returns the files written.

    ``single``: write the one frame as ``summary.png``; otherwise ``frame_<t>.png`` each (+ ``sequence.<video>``,
    ``video`` being ``"gif"`` or ``"mp4"``). ``progress``: a progress bar (tqdm, on stderr) over the panels.
    """
    from PIL import Image
    from tqdm.auto import tqdm

    from epfv2_zoo.viz.sequence import render_sequence, summary_panel
    from epfv2_zoo.viz.style import figure_to_array

    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    pixels = []
    for t in tqdm(frames, desc="viz", unit="panel", leave=False, disable=not progress):
        fig = summary_panel(predictions.frame(t))
        fig.set_dpi(dpi)
        arr = figure_to_array(fig)
        path = out_dir / ("summary.png" if single else f"frame_{t:04d}.png")
        Image.fromarray(arr).save(path)
        written.append(path)
        pixels.append(arr)
    if video and not single:
        written.append(render_sequence(pixels, out_dir / f"sequence.{video}", fps=fps))
    return written


def synthetic_sequence(model, split: str, frames: int, seed: int = 0):
    """Sequence 0 of a synthetic ``split`` (``frames`` frames, B = 1) rendered for ``model``.

    Images at ``model.cfg.image_size`` with ``model.cfg.backbone.in_chans`` channels, through
    ``model.default_rig`` (``ValueError`` when that rig's views or image sizes do not match the model).
    """
    from epfv2_zoo.data.synthetic import SPLITS, SyntheticConfig, SyntheticEgoDataset

    if split not in SPLITS or split == "unlabeled":
        raise ValueError(f"--split must be a labelled synthetic split {[s for s in SPLITS if s != 'unlabeled']}, "
                         f"got {split!r}")
    if frames < 1:
        raise ValueError(f"--frames must be >= 1, got {frames}")
    rig, cfg_model = model.default_rig, model.cfg
    h, w = (int(x) for x in cfg_model.image_size)
    sizes = {(c.height, c.width) for c in rig.cameras}
    if rig.num_views != cfg_model.num_views or sizes != {(h, w)}:
        raise ValueError(f"the model's rig {rig.name!r} has {rig.num_views} views of sizes {sorted(sizes)} (H, W); "
                         f"the model takes {cfg_model.num_views} views of ({h}, {w})")
    counts = {f"{s}_sequences": int(s == split) for s in SPLITS}
    cfg = SyntheticConfig(image_size=(h, w), clip_len=frames, stride=frames, sequence_length=frames,
                          rig="headset-b" if rig.num_views == 3 else "default", channels=rig.channels, seed=seed,
                          cache=False, **counts)
    dataset = SyntheticEgoDataset(cfg, split)
    dataset.rig = rig  # the renderer takes any rig: render through the model's own cameras
    return dataset.sequence(0)


def model_predictions(name_or_path: str, split: str, frames: int, seed: int = 0, device="cpu"):
    """Load a model onto ``device``, run it (one batch forward, there) on :func:`synthetic_sequence` and return its
    Predictions."""
    import torch

    from epfv2_zoo.hub import load
    from epfv2_zoo.viz.io import predictions_from_model

    model = load(name_or_path, map_location=device)
    batch = synthetic_sequence(model, split, frames, seed).to(device)
    with torch.no_grad():
        output = model(batch)
    return predictions_from_model(batch, output, model.cfg.skeleton)


def write_predictions_rrd(preds, path: Path) -> Path:
    """A prediction file's frames as a Rerun recording, in the headset frame (the file holds no headset poses)."""
    import numpy as np

    from epfv2_zoo.viz.rerun_log import RerunSequence, write_rrd

    t = preds.num_frames
    seq = RerunSequence(skeleton=preds.skeleton, rig=None, world_from_headset=np.broadcast_to(np.eye(4), (t, 4, 4)),
                        pred_headset=preds.pred_headset, images=preds.images, gt_headset=preds.gt_headset,
                        gt_2d=preds.gt_2d, gt_visible=preds.gt_2d_valid, cholesky=preds.cholesky,
                        pred_2d=preds.pred_2d, pred_2d_valid=preds.pred_2d_valid)
    return write_rrd(path, seq)


def run(args: argparse.Namespace) -> int:
    from epfv2_zoo.viz.io import load_predictions, save_predictions

    if args.stride < 1:
        raise ValueError(f"--stride must be >= 1, got {args.stride}")
    device = resolve_device(args.device)
    if args.rerun is not None:
        from epfv2_zoo.viz.rerun_log import require_rerun

        require_rerun()
    if args.model is not None:
        preds = model_predictions(args.model, args.split, args.frames, args.seed, device)
        args.out.mkdir(parents=True, exist_ok=True)
        print(save_predictions(args.out / "predictions.npz", preds))
    else:
        if not args.predictions.is_file():
            raise FileNotFoundError(f"no prediction file {args.predictions}")
        preds = load_predictions(args.predictions)
    if args.frame is not None:
        if not 0 <= args.frame < preds.num_frames:
            raise ValueError(f"--frame {args.frame} out of range [0, {preds.num_frames})")
        frames, single = [args.frame], True
    else:
        frames, single = list(range(0, preds.num_frames, args.stride))[: args.max_frames], False
    written = write_outputs(preds, args.out, frames, video=args.video, fps=args.fps, dpi=args.dpi, single=single,
                            progress=not args.quiet)
    if args.rerun is not None:
        written.append(write_predictions_rrd(preds, args.rerun))
    for path in written:
        print(path)
    return 0
