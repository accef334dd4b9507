"""``epfv2 demo``: the main job, end to end on the built-in synthetic rig, in well under a minute on 2 CPU cores.

1. Load the bundled weights (``epfv2-mnv4s.synth``, EPFv2 MobileNetV4-S at 4 x 128 x 160, shipped inside the
   package) through :func:`epfv2_zoo.load`: offline, sha256-checked, the same code path as a Hub download. No
   training.
2. Stream held-out sequences of that model's synthetic test split frame by frame through ``model.stream()`` (the
   KV-cache tracker; ``--sequences``, default 4).
3. Print MPJPE / MPJVE / PA-MPJPE / per part (cm, headset frame) beside what the numbers must be read against:
   the same model fed blank images (what it gets from the headset trajectory alone) and another sequence's images
   (with its own headset poses: whether it follows what its cameras show), and the mean training pose (no input at
   all); then the per-frame latency.
4. Write ``demo.png`` (every view with 2D overlays, the 3D skeleton, uncertainty) and ``demo.gif`` of the first
   sequence, ``demo.rrd`` (a Rerun recording of it, when rerun-sdk is installed) and ``report.json``.

``--train`` (opt-in) first trains a paper-sized model (``--model``, default ``epfv2-r18``) with its synthetic recipe
for a bounded time, publishes it as ``<model>.demo`` into ``<out>/published`` and loads it back from there (a weight
of the zoo's name, trained or planned, is never shadowed). On a CPU that shows the training and publishing pipeline,
not a useful model: a few minutes give the ResNet-18 fewer than a hundred optimiser steps, and it stays near the
mean-pose baseline (the command says so before it starts).

``--device`` (:mod:`epfv2_zoo.commands.device`) is where the model streams; ``--quiet`` leaves out the ``[demo]``
status lines and keeps the results.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from epfv2_zoo.commands.device import add_device, resolve_device
from epfv2_zoo.commands.flags import DEFAULT_WEIGHTS, add_deprecated, add_quiet
from epfv2_zoo.viz.rerun_log import INSTALL_HINT

#: What ``--train`` trains by default, and the synthetic recipe of each trainable record.
DEFAULT_TRAIN = "epfv2-r18"
#: (Not epfv2-mnv4s: it ships trained, from a two-stage recipe a bounded one-stage run would only shadow.)
TRAIN_RECIPES = {"epfv2-r18": "synthetic_r18"}
#: Training sequences --train renders (a bounded run sees few of them anyway).
TRAIN_SEQUENCES = 8


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default=None, metavar="NAME",
                        help=f"the weights to run (default {DEFAULT_WEIGHTS}, bundled; with --train: the record to "
                             f"train, default {DEFAULT_TRAIN})")
    add_deprecated(parser, "--name", "--model", dest="model")
    parser.add_argument("--out", default="demo_outputs",
                        help="folder for the report, PNG and GIF (default demo_outputs)")
    parser.add_argument("--sequences", type=int, default=4,
                        help="held-out test sequences of the model's recipe to stream (default 4)")
    parser.add_argument("--gif-frames", type=int, default=30, help="frames in the GIF, evenly spaced (default 30)")
    parser.add_argument("--train", action="store_true",
                        help="train a paper-sized model first (bounded; on a CPU it stays near the mean pose)")
    parser.add_argument("--train-minutes", type=float, default=4.0,
                        help="--train: wall-clock bound in minutes (default 4)")
    parser.add_argument("--train-steps", type=int, default=300, help="--train: bound in optimiser steps (default 300)")
    add_device(parser)
    add_quiet(parser, help="no [demo] status lines, only the results")


def _train_and_publish(name: str, minutes: float, steps: int, out: Path, say=print) -> Path:
    """Train the architecture ``name`` with its synthetic recipe and publish it as ``<name>.demo``; returns the repo
    folder (``say`` prints the status lines)."""
    from epfv2_zoo.cli import main as cli_main
    from epfv2_zoo.hub import publish_checkpoint

    if name not in TRAIN_RECIPES:
        raise ValueError(f"--train trains one of {sorted(TRAIN_RECIPES)}, not {name!r}; the bundled "
                         f"{DEFAULT_WEIGHTS} has its own two-stage recipes (its model card lists the commands)")
    recipe = TRAIN_RECIPES[name]
    root = out / "train"
    hh, mm = divmod(max(int(minutes * 60), 60), 3600)
    max_time = f"00:{hh:02d}:{mm // 60:02d}:{mm % 60:02d}"
    say(f"[demo] --train: {name} with recipe {recipe}, at most {steps} steps / {max_time} (dd:hh:mm:ss).\n"
          f"[demo] What to expect on a CPU: fewer than a hundred optimiser steps, a model still near the mean-pose "
          f"baseline. This shows the pipeline (train, publish, load, stream), not a useful model; the model "
          f"that learns on a CPU is the bundled {DEFAULT_WEIGHTS} (run `epfv2 demo` without --train).")
    code = cli_main(["fit", "--config", recipe, "--trainer.max_steps", str(steps), "--trainer.max_time", max_time,
                     "--trainer.default_root_dir", str(root), "--trainer.val_check_interval", str(steps),
                     "--data.init_args.config.train_sequences", str(TRAIN_SEQUENCES)])
    if code:
        raise RuntimeError(f"training {name} failed (exit status {code})")
    ckpt = root / "checkpoints" / "last.ckpt"
    if not ckpt.is_file():
        found = sorted(root.rglob("*.ckpt"), key=lambda p: p.stat().st_mtime)
        if not found:
            raise RuntimeError(f"training wrote no checkpoint under {root}")
        ckpt = found[-1]
    demo_name = f"{name}.demo"  # not the record's name: its weights (bundled, or planned) are other ones
    trained = (f"The built-in synthetic egocentric rig (epfv2_zoo.data.synthetic) - not real data: recipe {recipe} "
               f"on {TRAIN_SEQUENCES} sequences, at most {steps} optimiser steps or {minutes:g} minutes, by `epfv2 demo --train`.")
    folder = publish_checkpoint(ckpt, out / "published" / demo_name, demo_name, repo_id=f"local/{demo_name}",
                                training_data=trained)
    say(f"[demo] published {demo_name} to {folder.path}; loading it from there")
    return folder.path


def _held_out_sequences(model, count: int):
    """``(the model's recipe data config, the first ``count`` sequences of its synthetic test split)``, on the CPU."""
    from epfv2_zoo.evaluation.synthetic import synthetic_config_of_recipe
    from epfv2_zoo.data.synthetic import SyntheticEgoDataset

    cfg, _ = synthetic_config_of_recipe(model.hub_info.config.training.recipe or TRAIN_RECIPES[DEFAULT_TRAIN])
    if not 1 <= count <= cfg.test_sequences:
        raise ValueError(f"--sequences must be in [1, {cfg.test_sequences}] (the test split's size), got {count}")
    test = SyntheticEgoDataset(cfg, "test")
    return cfg, [test.sequence(i) for i in range(count)]


def _row(name: str, values: dict, parts: list[str]) -> str:
    pa = f"{values['pa_mpjpe']:9.2f}" if "pa_mpjpe" in values else f"{'-':>9}"
    return (f"  {name:<28}{values['mpjpe']:7.2f}{values['mpjve']:7.2f}{pa}"
            + "".join(f"{values[f'mpjpe/{p}']:10.2f}" for p in parts))


def _write_rrd(seq, output, model, path: Path):
    """The first sequence as a Rerun recording (``rerun out.rrd`` opens it); None when rerun-sdk is missing."""
    from epfv2_zoo.errors import MissingExtraError
    from epfv2_zoo.viz.rerun_log import sequence_from_batch, write_rrd

    try:
        return write_rrd(path, sequence_from_batch(seq, model.default_rig, output, model.cfg.skeleton),
                         recording_name=f"epfv2 demo: {model.hub_info.name}")
    except MissingExtraError:
        return None


def run(args: argparse.Namespace) -> int:
    import torch

    from epfv2_zoo.data.synthetic import SyntheticEgoDataset
    from epfv2_zoo.evaluation.baselines import mean_pose_metrics
    from epfv2_zoo.evaluation.streamed import stream_batch, stream_probe_metrics
    from epfv2_zoo.hub import load
    from epfv2_zoo.viz import render_sequence, save_figure, summary_panel
    from epfv2_zoo.viz.io import predictions_from_model

    t_start = time.perf_counter()
    device = resolve_device(args.device)

    def say(line: str) -> None:
        if not args.quiet:
            print(line)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = args.model or (DEFAULT_TRAIN if args.train else DEFAULT_WEIGHTS)
    model = load(_train_and_publish(name, args.train_minutes, args.train_steps, out, say) if args.train else name,
                 map_location=device)
    info = model.hub_info
    where = f"{info.repo_id}@{(info.commit or '')[:12]}" if info.repo_id else str(info.folder)
    say(f"[demo] loaded {info.name} ({info.source}, {where}, sha256 {'verified' if info.verified else 'not pinned'}) "
        f"on {device}")
    data_cfg, seqs = _held_out_sequences(model, args.sequences)
    on_device = [seq.to(device) for seq in seqs]  # the metrics compare predictions and labels where they are
    seconds: list[float] = []
    first = stream_batch(model, on_device[0], seconds=seconds)  # the figures' sequence, each step timed
    # another clip's images need a second sequence (--sequences 1 leaves that row out)
    probe_rows = {"blank": "blank images", "other": "another clip's images"}
    if len(seqs) == 1:
        del probe_rows["other"]
    probes = stream_probe_metrics(model, on_device, modes=("real", *probe_rows), pa_mpjpe=True)
    mean_pose = mean_pose_metrics(SyntheticEgoDataset(data_cfg, "train"), seqs, model.skeleton)  # labels only
    baselines = {**{row: probes[mode] for mode, row in probe_rows.items()}, "mean training pose": mean_pose}
    rows = {name: probes["real"], **{f"  with {row}": probes[mode] for mode, row in probe_rows.items()},
            "mean training pose": mean_pose}
    parts = list(dict(model.skeleton.part_groups))
    latency = sorted(seconds[1:])
    frames = sum(s.num_frames for s in seqs)
    report = {"model": name, "rig": model.default_rig.name, "sequences": len(seqs), "frames": frames, "units": "cm",
              "streamed": probes["real"], "baselines": baselines,
              "latency_ms_median": 1000 * latency[len(latency) // 2], "threads": torch.get_num_threads(),
              "device": str(device)}
    print(f"\n[demo] streamed {len(seqs)} held-out synthetic sequences, {frames} frames ({model.default_rig.name}, "
          f"{model.cfg.num_views} views of {model.cfg.image_size[0]}x{model.cfg.image_size[1]}); cm, headset frame")
    print(f"  {'':<28}{'MPJPE':>7}{'MPJVE':>7}{'PA-MPJPE':>9}" + "".join(f"{p:>10}" for p in parts))
    for row_name, values in rows.items():
        print(_row(row_name, values, parts))
    notes = {"blank": "blank images: every pixel set to the sequence's mean",
             "other": "another clip's images: those of another held-out sequence"}
    lines = [*(notes[mode] for mode in probe_rows), "headset poses kept; mean training pose: no input"]
    print("  (" + ";\n   ".join(lines) + ")")
    where = f"CPU, {report['threads']} threads" if device.type == "cpu" else str(device)
    print(f"  latency {report['latency_ms_median']:.1f} ms per frame (median, eager fp32, {where})")
    seq = seqs[0]
    preds = predictions_from_model(seq, first, model.cfg.skeleton)
    mid = seq.num_frames // 2
    png = save_figure(summary_panel(preds.frame(mid), title=f"{name}, frame {mid}"), out / "demo.png")
    step = max(seq.num_frames // max(args.gif_frames, 1), 1)
    gif = render_sequence([preds.frame(t) for t in range(0, seq.num_frames, step)], out / "demo.gif", fps=10)
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    rrd = _write_rrd(seq, first, model, out / "demo.rrd")
    print(f"  wrote {png}, {gif}, {rrd or '(no demo.rrd: ' + INSTALL_HINT + ')'} and {out / 'report.json'} "
          f"({time.perf_counter() - t_start:.0f} s in all)")
    return 0
