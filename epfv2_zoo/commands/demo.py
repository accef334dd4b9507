"""``epfv2 demo``: the main job, end to end on the built-in synthetic rig.

1. Get the weights of ``--name`` (default ``epfv2-r18``) through :func:`epfv2_zoo.load`, exactly as a user would from
   the Hub. Where the Hub is out of reach and nothing is cached (as on an offline machine), train the model with the
   synthetic recipe (bounded in time, with a progress bar), publish the checkpoint into a local Hub-layout repo
   (the Hugging Face cache), and load it back by name.
2. Stream a held-out synthetic test sequence frame by frame through ``model.stream(rig)`` (the KV-cache tracker).
3. Print MPJPE / MPJVE / PA-MPJPE / per-part errors (cm, headset frame) and the per-frame latency.
4. Write the visualisations: a summary PNG (every view with 2D overlays, the 3D skeleton, uncertainty) and a GIF.

A second run finds the weights in the cache and skips training.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_RECIPES = {"epfv2-r18": "synthetic_r18.yaml", "epfv2-mnv4s": "synthetic_mnv4s.yaml"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--name", default="epfv2-r18", help="weight name to load (default: epfv2-r18)")
    parser.add_argument("--out", default="demo_outputs", help="folder for the report, PNG and GIF")
    parser.add_argument("--train-minutes", type=float, default=4.0,
                        help="wall-clock bound of the fallback training when no weights are available (default 4)")
    parser.add_argument("--train-steps", type=int, default=300, help="step bound of the fallback training")
    parser.add_argument("--retrain", action="store_true", help="train and publish even if weights are cached")
    parser.add_argument("--frames", type=int, default=90, help="frames of the held-out sequence to stream")
    parser.add_argument("--gif-frames", type=int, default=30, help="frames in the GIF (evenly spaced)")


def _train_and_publish(name: str, minutes: float, steps: int, out: Path) -> None:
    """Train ``name`` with its synthetic recipe, publish it and install it in the local HF cache."""
    from epfv2_zoo.cli import main as cli_main
    from epfv2_zoo.hub import get_record, install_to_cache, publish_checkpoint

    recipe = REPO_ROOT / "recipes" / DEFAULT_RECIPES.get(name, "synthetic_r18.yaml")
    if not recipe.is_file():
        raise SystemExit(f"the synthetic recipe {recipe} is missing (run the demo from a clone of the repository)")
    root = out / "train"
    hh, mm = divmod(max(int(minutes * 60), 60), 3600)
    max_time = f"00:{hh:02d}:{mm // 60:02d}:{mm % 60:02d}"
    print(f"[demo] training {name} with {recipe.relative_to(REPO_ROOT)} for at most {steps} steps / {max_time} "
          "(the Hub is unreachable and nothing is cached)")
    cli_main(["fit", "--config", str(recipe), "--trainer.max_steps", str(steps), "--trainer.max_time", max_time,
              "--trainer.default_root_dir", str(root), "--trainer.val_check_interval", str(steps),
              f"--trainer.callbacks.dirpath={root / 'checkpoints'}",
              "--data.init_args.config.train_sequences", "8"])
    ckpt = root / "checkpoints" / "last.ckpt"
    if not ckpt.is_file():
        found = sorted(root.rglob("*.ckpt"), key=lambda p: p.stat().st_mtime)
        if not found:
            raise SystemExit(f"training wrote no checkpoint under {root}")
        ckpt = found[-1]
    record = get_record(name)
    folder = publish_checkpoint(ckpt, out / "published" / name, name, repo_id=record.repo_id,
                                training_data=record.training_data)
    commit = install_to_cache(folder.path, record.repo_id)
    print(f"[demo] published {name} to {folder.path} and installed it in the local Hugging Face cache as "
          f"{record.repo_id}@{commit[:12]}")


def _load_or_train(args: argparse.Namespace, out: Path):
    from epfv2_zoo.hub import HubUnreachableError, NotYetTrainedError, load

    if not args.retrain:
        try:
            model = load(args.name)
            print(f"[demo] loaded {args.name} from {model.hub_info.source} ({model.hub_info.repo_id})")
            return model
        except (NotYetTrainedError, HubUnreachableError) as err:
            print(f"[demo] {type(err).__name__}: {str(err).splitlines()[0][:200]}")
    _train_and_publish(args.name, args.train_minutes, args.train_steps, out)
    model = load(args.name)
    print(f"[demo] loaded {args.name} back by name from the local cache ({model.hub_info.repo_id})")
    return model


def _held_out_sequence(model, frames: int):
    """Sequence 0 of the synthetic test split, rendered at the model's input size with its rig."""
    from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset

    cfg = SyntheticConfig(image_size=tuple(model.cfg.image_size), clip_len=1, stride=1, sequence_length=frames,
                          train_sequences=0, val_sequences=0, test_sequences=1, unlabeled_sequences=0,
                          shifted_sequences=0, headset_b_train_sequences=0, headset_b_test_sequences=0,
                          channels=model.cfg.backbone.in_chans)
    return SyntheticEgoDataset(cfg, "test").sequence(0)


def run(args: argparse.Namespace) -> int:
    import torch

    from epfv2_zoo.metrics.functional import mpjpe, mpjve, pa_mpjpe, per_part_mpjpe
    from epfv2_zoo.models.epfv2 import EPFv2Output
    from epfv2_zoo.viz import render_sequence, save_figure, summary_panel
    from epfv2_zoo.viz.io import predictions_from_model

    t_start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = _load_or_train(args, out)
    seq = _held_out_sequence(model, args.frames)
    rig = model.default_rig
    tracker = model.stream(seq.rig)
    frames, latencies = [], []
    for t in range(seq.num_frames):
        start = time.perf_counter()
        frames.append(tracker.step(seq.images[:, t], seq.world_from_headset[:, t]))
        latencies.append(time.perf_counter() - start)
    stacked = EPFv2Output(**{k: (torch.stack([getattr(f, k) for f in frames], dim=1)
                                 if getattr(frames[0], k) is not None else None) for k in frames[0].__dict__})
    pred, gt, valid = stacked.joints_headset, seq.joints_headset, seq.joint_valid
    groups = dict(model.skeleton.part_groups)
    report = {
        "model": args.name, "rig": rig.name, "frames": seq.num_frames,
        "mpjpe_cm": 100 * float(mpjpe(pred, gt, valid)), "mpjve_cm": 100 * float(mpjve(pred, gt, valid)),
        "pa_mpjpe_cm": 100 * float(pa_mpjpe(pred, gt, valid)),
        "per_part_mpjpe_cm": {k: 100 * float(v) for k, v in per_part_mpjpe(pred, gt, groups, valid).items()},
        "latency_ms_median": 1000 * sorted(latencies[1:] or latencies)[len(latencies[1:] or latencies) // 2],
        "threads": torch.get_num_threads(),
    }
    print(f"\n[demo] streamed {seq.num_frames} frames of a held-out synthetic sequence ({rig.name}, "
          f"{model.cfg.num_views} views of {model.cfg.image_size[0]}x{model.cfg.image_size[1]})")
    print(f"  MPJPE    {report['mpjpe_cm']:6.2f} cm     MPJVE {report['mpjve_cm']:5.2f} cm/frame     "
          f"PA-MPJPE {report['pa_mpjpe_cm']:6.2f} cm")
    print("  per part " + "  ".join(f"{k} {v:.2f}" for k, v in report["per_part_mpjpe_cm"].items()) + " (cm)")
    print(f"  latency  {report['latency_ms_median']:.1f} ms per frame (median, eager fp32, CPU, "
          f"{report['threads']} threads)")
    preds = predictions_from_model(seq, stacked, model.cfg.skeleton)
    mid = seq.num_frames // 2
    png = save_figure(summary_panel(preds.frame(mid), title=f"{args.name}, frame {mid}"), out / "demo.png")
    step = max(seq.num_frames // max(args.gif_frames, 1), 1)
    gif = render_sequence([preds.frame(t) for t in range(0, seq.num_frames, step)], out / "demo.gif", fps=10)
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"  wrote {png}, {gif} and {out / 'report.json'} ({time.perf_counter() - t_start:.0f} s in all)")
    return 0
