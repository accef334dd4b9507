"""``epfv2 prepare SOURCE ... --out SHARDS``: decode and resize a dataset once into litdata shards for training.

* ``epfv2 prepare egobody3m ROOT --rig rig.json --split train [--splits-file F] --image-size H W --out SHARDS``
* ``epfv2 prepare ego4view ROOT --calibration DIR --split train --image-size H W --out SHARDS``
* ``epfv2 prepare synthetic [--recipe NAME] --split train --out SHARDS`` (the recipe's synthetic data config; default
  ``synthetic_r18``)
* ``epfv2 prepare folder ROOT --rig rig.json [--poses poses.json] [--pattern P] --image-size H W --out SHARDS``
  (unlabeled frames, e.g. the ALS pool)

Common: ``--clip-len``, ``--stride``, ``--resize-mode``, ``--on-error``, ``--format raw|jpeg``, ``--workers N``.
Each clip is exactly what the folder reader serves (the rig resized with the images, so the calibration matches the
2D labels); ``--split val`` reads the lists' ``validation`` entry (the zoo says ``val`` everywhere; ``validation``
is the old spelling, kept with a notice); a killed job resumes when the same command runs again
(:mod:`epfv2_zoo.data.shards.writer`). Train on
the result with ``data: {class_path: epfv2_zoo.train.data.ShardDataModule, init_args: {train: SHARDS, ...}}``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from epfv2_zoo.commands.flags import add_image_size, add_quiet, add_split

KINDS = ("egobody3m", "ego4view", "synthetic", "folder")
#: The splits of the EgoBody3M and Ego4View lists, in the zoo's names.
SPLITS = ("train", "val", "test")


def _common(p: argparse.ArgumentParser, sized: bool = True, clips: bool = True) -> None:
    p.add_argument("--out", type=Path, required=True, help="shard folder to write (created; resumed if unfinished)")
    p.add_argument("--format", choices=("raw", "jpeg"), default="raw",
                   help="images as uint8 arrays (raw, default: fastest to read) or JPEG at the training size "
                        "(about 10x smaller)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    add_quiet(p)
    if not sized:  # the synthetic source takes its size and clips from the recipe
        return
    add_image_size(p, required=True, help="training size in pixels, height and width, every view is resized to")
    if clips:
        p.add_argument("--clip-len", type=int, default=16, help="frames per clip (default 16)")
        p.add_argument("--stride", type=int, default=None, help="frames between clip starts (default: clip length)")
    p.add_argument("--resize-mode", choices=("resize", "pad"), default="resize",
                   help="stretch per axis (resize, default) or keep the aspect and pad")
    p.add_argument("--on-error", choices=("raise", "skip"), default="raise",
                   help="a bad file stops the job (raise, default) or is logged and its clip left out (skip)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="kind", metavar="SOURCE", required=True)
    p = sub.add_parser("egobody3m", help="the EgoBody3M layout (frameNNNN_cam{k}.jpg + frameNNNN.json)")
    p.add_argument("root", help="folder of sequence folders")
    p.add_argument("--rig", required=True, help="fitted rig file (epfv2 calibrate), cameras at their native sizes")
    add_split(p, default="train", choices=SPLITS, help="split of the splits file (default train)")
    p.add_argument("--splits-file", default=None, help="JSON of the split lists (default: ROOT/splits.json)")
    _common(p)
    p = sub.add_parser("ego4view", help="Ego4View-Syn (single RGB frames, 4 fisheye views)")
    p.add_argument("root", help="dataset root (split .txt files + character folders)")
    p.add_argument("--calibration", required=True, help="folder of camera_<name>.json OCamCalib files")
    add_split(p, default="train", choices=SPLITS, help="split of the dataset's lists (default train)")
    _common(p, clips=False)  # single frames
    p = sub.add_parser("synthetic", help="the built-in synthetic rig (a recipe's synthetic data config)")
    p.add_argument("--recipe", default="synthetic_r18", help="recipe whose data config to use (default synthetic_r18)")
    add_split(p, default="train", help="synthetic split: train, val, test, unlabeled, ... (default train)")
    _common(p, sized=False)
    p = sub.add_parser("folder", help="a folder of frames (<frame>_cam{k}.jpg), unlabeled")
    p.add_argument("root", help="folder of sequence folders")
    p.add_argument("--rig", required=True, help="the headset's rig file, cameras at their native sizes")
    p.add_argument("--poses", default=None, help="JSON of world_from_headset per sequence and frame")
    p.add_argument("--pattern", default="{frame}_cam{view}.jpg", help="image name pattern")
    _common(p)


def _sized(args: argparse.Namespace) -> dict:
    sized = {"image_size": tuple(args.image_size), "resize_mode": args.resize_mode, "on_error": args.on_error}
    if hasattr(args, "clip_len"):
        sized.update(clip_len=args.clip_len, stride=args.stride)
    return sized


def _synthetic_config(recipe: str):
    """The synthetic data config of a recipe that trains on the synthetic rig (supervised or ALS), at the input size of
    the recipe's model."""
    from epfv2_zoo.evaluation.synthetic import SYNTHETIC_ALS_DATAMODULE, SYNTHETIC_DATAMODULE, synthetic_config_of_recipe

    return synthetic_config_of_recipe(recipe, (SYNTHETIC_DATAMODULE, SYNTHETIC_ALS_DATAMODULE))[0]


def _listed(split: str) -> str:
    """The name the EgoBody3M / Ego4View lists give a zoo split (``val`` -> ``validation``)."""
    from epfv2_zoo.data.synthetic.export import OFFICIAL_SPLIT

    return OFFICIAL_SPLIT[split]


def build_source(args: argparse.Namespace):
    """The :class:`~epfv2_zoo.data.shards.ShardSource` the command line describes."""
    from epfv2_zoo.data.ego4view import Ego4ViewConfig
    from epfv2_zoo.data.egobody3m import EgoBody3MConfig
    from epfv2_zoo.data.folder import FrameFolderConfig
    from epfv2_zoo.data.shards import ShardSource

    if args.kind == "synthetic":
        return ShardSource("synthetic", _synthetic_config(args.recipe), split=args.split)
    if args.kind == "egobody3m":
        splits = args.splits_file or str(Path(args.root) / "splits.json")
        if not Path(splits).is_file():
            raise ValueError(f"no splits file {splits}: pass --splits-file (the official lists: egobody3m_splits.json)")
        return ShardSource("egobody3m", EgoBody3MConfig(root=args.root, rig_file=args.rig, split=_listed(args.split),
                                                        splits_file=splits, **_sized(args)))
    if args.kind == "ego4view":
        return ShardSource("ego4view", Ego4ViewConfig(root=args.root, calibration_dir=args.calibration,
                                                      split=_listed(args.split), **_sized(args)))
    return ShardSource("folder", FrameFolderConfig(root=args.root, rig_file=args.rig, pattern=args.pattern,
                                                   poses_file=args.poses, **_sized(args)))


def run(args: argparse.Namespace) -> int:
    import sys

    from epfv2_zoo.data.shards import prepare_shards

    source = build_source(args)
    manifest = prepare_shards(source, args.out, num_workers=args.workers, image_format=args.format,
                              command=["epfv2", *sys.argv[1:]], progress=not args.quiet)
    print(json.dumps({"out": str(args.out), "clips": manifest.num_clips, "source_clips": manifest.source_clips,
                      "image_size": list(manifest.image_size), "format": manifest.image_format}))
    return 0
