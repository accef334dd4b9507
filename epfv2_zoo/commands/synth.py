"""``epfv2 synth``: write synthetic sequences to disk in a real dataset's layout, or draw a preview of one frame.

* ``epfv2 synth --out DIR --format egobody3m --sequences N [--rig default|headset-b] [--split train]
  [--frames T] [--image-size H W] [--seed S]`` (``--image-size``: the model's input size; default the default model's,
  :func:`default_image_size`) renders sequences ``0..N-1`` of a synthetic split and writes
  the EgoBody3M layout (:mod:`epfv2_zoo.data.synthetic.export`): ``DIR/<seq_id>/frameNNNN_cam{k}.jpg`` +
  ``frameNNNN.json``, ``DIR/rig.json`` and ``DIR/splits.json``. Read it back with
  ``EgoBody3MDataset(EgoBody3MConfig(root=DIR, rig_file=DIR/rig.json, splits_file=DIR/splits.json, ...))``
  (any camera count: ``--rig headset-b`` gives cam0..cam2). Same seed, same files.
* ``epfv2 synth --rerun out.rrd [--split ...] [--frames T]`` writes sequence 0 of the split as a Rerun recording
  (:mod:`epfv2_zoo.viz.rerun_log`) to browse the synthetic data and its labels.
* ``--format frames`` writes each sequence as a recording for ``epfv2 track``: ``DIR/<seq_id>/NNNN_cam{k}.jpg`` +
  ``DIR/<seq_id>/poses.json``, with ``DIR/rig.json``.
* ``epfv2 synth --preview out.png [--rig ...] [--split ...] [--image-size H W] [--seed S] [--frame K]`` draws
  the views of frame ``K`` (default: the middle of a ``--frames`` sequence) of sequence 0 of the split with
  the ground-truth 2D joints (visible ones), with :func:`epfv2_zoo.viz.draw_views`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from epfv2_zoo.commands.flags import DEFAULT_WEIGHTS, add_image_size, add_quiet, add_split

FORMATS = ("egobody3m", "frames")
DEFAULT_FRAMES = 150


def default_image_size() -> tuple[int, int]:
    """``--image-size``'s default: the input size of the default weights (:data:`DEFAULT_WEIGHTS`, what ``epfv2
    track`` runs), from their record; the data has no size of its own."""
    from epfv2_zoo.hub.records import get_record

    size = get_record(DEFAULT_WEIGHTS).config.image_size
    return int(size[0]), int(size[1])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--out", type=Path, help="dataset folder to write (created)")
    mode.add_argument("--preview", type=Path, help="write a PNG of the views of one frame with its 2D joints")
    mode.add_argument("--rerun", type=Path, help="write a Rerun recording (.rrd) of sequence 0 of the split: views, "
                                                 "2D and 3D labels, headset and cameras (needs rerun-sdk)")
    parser.add_argument("--format", choices=FORMATS, default="egobody3m",
                        help="on-disk layout: egobody3m (default; the EgoBody3M loader reads it) or frames (a "
                             "recording as `epfv2 track` reads it: <frame>_cam{k}.jpg + poses.json)")
    parser.add_argument("--sequences", type=int, default=1, help="number of sequences to write (default 1)")
    parser.add_argument("--rig", choices=("default", "headset-b"), default="default",
                        help="synthetic rig (default: the EgoBody3M-like 4-camera rig)")
    add_split(parser, default="train", help="synthetic split (train, val, test, shifted, headset_b_train, "
                                            "headset_b_val, headset_b_test; default train)")
    parser.add_argument("--frames", type=int, default=DEFAULT_FRAMES, help=f"frames per sequence (default {DEFAULT_FRAMES})")
    h, w = default_image_size()
    add_image_size(parser, default=[h, w],
                   help=f"image size of every view in pixels, height and width (default {h} {w}: the input size of "
                        f"the default model {DEFAULT_WEIGHTS}; pass your model's, e.g. 256 320 for the EgoBody3M "
                        "presets)")
    parser.add_argument("--seed", type=int, default=0, help="master seed of the synthetic data (default 0)")
    parser.add_argument("--frame", type=int, default=None, help="--preview: frame to draw (default: the middle one)")
    add_quiet(parser)


def write_preview(path: Path, split: str, frames: int, frame: int | None, image_size: tuple[int, int], rig: str,
                  seed: int) -> Path:
    """Draw frame ``frame`` of sequence 0 of ``split`` (all views, ground-truth 2D joints) to ``path``."""
    from dataclasses import replace

    import torch

    from epfv2_zoo.body import EGOBODY3M_SKELETON
    from epfv2_zoo.data.synthetic import SyntheticEgoDataset
    from epfv2_zoo.data.synthetic.dataset import single_split_config
    from epfv2_zoo.viz import draw_views, save_figure

    cfg = single_split_config(split, 1, frames, image_size, rig, seed)
    k = frames // 2 if frame is None else frame
    if not 0 <= k < frames:
        raise ValueError(f"--frame {k} out of range [0, {frames})")
    # one-frame clips without the cache: only frame k is rendered (pixels equal the full sequence's)
    dataset = SyntheticEgoDataset(replace(cfg, clip_len=1, stride=1), split)
    clip = dataset[k]
    gt, visible = clip.joints_2d[0, 0], clip.visibility[0, 0]
    names = dataset.rig.camera_names
    # ground truth only: the prediction slot gets the same points, all marked invalid (nothing drawn)
    fig = draw_views(clip.images[0, 0], gt, torch.zeros_like(visible), gt, visible, skeleton=EGOBODY3M_SKELETON,
                     titles=[f"view {v} ({n})" for v, n in enumerate(names)])
    first = fig.axes[0]
    first.legend(handles=[c for c in first.collections if c.get_gid() == "gt_bones"], loc="lower left", fontsize=7,
                 framealpha=0.6)
    h, w = cfg.image_size
    fig.suptitle(f"synthetic {split} sequence 0, frame {k} ({dataset.rig.name}, {h}x{w}, seed {seed})", fontsize=9, y=0.995)
    fig.subplots_adjust(top=0.84)
    return save_figure(fig, path)


def write_synthetic_rrd(path: Path, split: str, frames: int, image_size: tuple[int, int], rig: str, seed: int) -> Path:
    """Sequence 0 of ``split`` (its views, 2D and 3D labels, headset path and cameras) as a Rerun recording."""
    from epfv2_zoo.data.synthetic import SyntheticEgoDataset
    from epfv2_zoo.data.synthetic.dataset import single_split_config
    from epfv2_zoo.viz.rerun_log import require_rerun, sequence_from_batch, write_rrd

    require_rerun()
    if split == "unlabeled":
        raise ValueError("the unlabeled split has no labels to show; pick a labelled split")
    dataset = SyntheticEgoDataset(single_split_config(split, 1, frames, image_size, rig, seed), split)
    return write_rrd(path, sequence_from_batch(dataset.sequence(0), dataset.rig),
                     recording_name=f"synthetic {split} sequence 0 ({dataset.rig.name}, seed {seed})")


def run(args: argparse.Namespace) -> int:
    from epfv2_zoo.data.synthetic.dataset import single_split_config
    from epfv2_zoo.data.synthetic.export import export_synthetic

    image_size = (int(args.image_size[0]), int(args.image_size[1]))
    if args.rerun is not None:
        print(write_synthetic_rrd(args.rerun, args.split, args.frames, image_size, args.rig, args.seed))
        return 0
    if args.preview is not None:
        path = write_preview(args.preview, args.split, args.frames, args.frame, image_size, args.rig, args.seed)
        print(path)
        return 0
    cfg = single_split_config(args.split, args.sequences, args.frames, image_size, args.rig, args.seed)
    result = export_synthetic(cfg, args.split, args.out, layout=args.format, progress=not args.quiet)
    print(f"wrote {len(result.sequence_ids)} sequence(s) of {cfg.sequence_length} frames to {result.root}: "
          f"{', '.join(result.sequence_ids)}")
    print(f"rig file {result.rig_file}, splits file {result.splits_file}")
    return 0
