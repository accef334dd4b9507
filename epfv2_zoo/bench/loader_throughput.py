"""Loader throughput: views/s the raw EgoBody3M folder reader and the litdata shards deliver, side by side.

The data imitates EgoBody3M's files: synthetic sequences in the EgoBody3M layout (``epfv2 synth``), each camera's
JPEGs resized to EgoBody3M's native size (:data:`EGOBODY3M_NATIVE_SIZES`: cam0/cam3 636x480, cam1/cam2 1280x1024)
with its rig camera and JSON pixels rescaled to match, so the reader does the work it does on the real dataset:
decode every full-resolution JPEG, resize it to the training size. (Rendered images are smoother than real ones,
which makes JPEG decoding a little cheaper than on real frames.) The shards are written from that folder by
:func:`~epfv2_zoo.data.shards.prepare_shards` (resized once to ``--image-size``), so both readers serve the same clips.

Each reader is timed with 0, 1 and 2 loader workers: whole epochs, at least ``--seconds``, after a first batch that
pays the workers' start-up. "views/s per core" divides by the workers (0 workers: the main process, one core);
"paper steps/s" is views/s / 1,024, the optimiser steps per second that loader could feed at the paper's batch (16
clips x 16 frames x 4 views). No network runs (no ``--device``). Entry points: ``epfv2 bench loader-throughput [--out
docs/results/loader_throughput.md]`` (the table, with the command that made it, as a results page) and
``python benchmarks/loader_throughput.py``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from PIL import Image
from torch.utils.data import DataLoader

from epfv2_zoo.bench import cpu
from epfv2_zoo.bench.progress import progress_log
from epfv2_zoo.data.batch import collate_batches
from epfv2_zoo.data.egobody3m import EgoBody3MConfig, EgoBody3MDataset
from epfv2_zoo.data.synthetic import SyntheticConfig
from epfv2_zoo.data.synthetic.export import RIG_FILE, export_synthetic
from epfv2_zoo.geometry.named_rigs import PAPER_IMAGE_SIZE
from epfv2_zoo.geometry.rig import Rig

HELP = ("Views/s of the raw EgoBody3M folder reader and of litdata shards, side by side, on data at EgoBody3M's "
        "native camera sizes (loader workers on the CPU; no network).")

#: The flags shared with every command (added by ``epfv2 bench``).
GRAMMAR = {"image_size": f"training size the readers resize to, in pixels (default {PAPER_IMAGE_SIZE[0]} "
                         f"{PAPER_IMAGE_SIZE[1]}, the paper's EgoBody3M input)",
           "quiet": "no progress lines on stderr (the table is printed all the same)"}

#: ``--image-size``'s default is the paper's EgoBody3M training size, :data:`PAPER_IMAGE_SIZE` (H, W).
#: The size (H, W) the synthetic views are rendered at before each camera is resized to its native size (the data's
#: content only; what docs/results/loader_throughput.md was measured with).
RENDER_SIZE = (96, 120)
#: (width, height) of EgoBody3M's cameras cam0..cam3 (``../shared/reference/datasets.md``).
EGOBODY3M_NATIVE_SIZES = ((636, 480), (1280, 1024), (1280, 1024), (636, 480))
#: The paper's batch (Sec. 4.1): 16 clips x 16 frames x 4 views per optimiser step.
PAPER_VIEWS_PER_STEP = 16 * 16 * 4


def write_native_size_dataset(out: Path, sequences: int, frames: int, scale: float = 1.0,
                              render_size: tuple[int, int] = RENDER_SIZE) -> Path:
    """Synthetic EgoBody3M-layout sequences rendered at ``render_size``, then each camera resized to its native size x
    ``scale``; returns ``out``."""
    export_synthetic(SyntheticConfig(image_size=render_size, train_sequences=sequences, sequence_length=frames,
                                     clip_len=min(16, frames)), "train", out, progress=False)
    rig = Rig.load(out / RIG_FILE)
    sizes = [(round(w * scale), round(h * scale)) for w, h in EGOBODY3M_NATIVE_SIZES[:rig.num_views]]
    factors = [(w / cam.width, h / cam.height) for (w, h), cam in zip(sizes, rig.cameras)]
    Rig(name=rig.name, cameras=tuple(cam.resized(w, h) for (w, h), cam in zip(sizes, rig.cameras)),
        channels=rig.channels).save(out / RIG_FILE)
    for seq in sorted(p for p in out.iterdir() if p.is_dir()):
        for image in seq.glob("frame*_cam*.jpg"):
            k = int(image.stem.rsplit("cam", 1)[1])
            with Image.open(image) as img:
                img.resize(sizes[k], Image.BILINEAR).save(image, quality=95)
        for record_file in seq.glob("frame*.json"):
            record = json.loads(record_file.read_text())
            for k, (sx, sy) in enumerate(factors):
                key = f"projected_joint_positions_cam{k}_px"
                record[key] = [[(u + 0.5) * sx - 0.5, (v + 0.5) * sy - 0.5, d] for u, v, d in record[key]]
            record_file.write_text(json.dumps(record, indent=2))
    return out


@dataclass
class Throughput:
    """One row: ``reader`` (``"raw folder"`` / ``"shards"``) with ``workers`` loader processes."""

    reader: str
    workers: int
    views: int
    seconds: float

    @property
    def views_per_s(self) -> float:
        return self.views / self.seconds

    @property
    def views_per_s_per_core(self) -> float:
        return self.views_per_s / max(self.workers, 1)

    @property
    def paper_steps_per_s(self) -> float:
        """Optimiser steps per second this loader can feed at the paper's 1,024 views per step."""
        return self.views_per_s / PAPER_VIEWS_PER_STEP


def time_loader(loader, reader: str, workers: int, min_seconds: float = 5.0) -> Throughput:
    """Steady-state views/s: the clock starts after the first batch (worker start-up, first chunk opened), then
    ``loader`` is iterated epoch after epoch (its workers persist) until ``min_seconds`` have passed and an epoch
    ended."""
    views, start = 0, None
    while start is None or time.perf_counter() - start < min_seconds:
        for batch in loader:
            if start is None:
                start = time.perf_counter()
                continue
            views += batch.batch_size * batch.num_frames * batch.num_views
        if views == 0 and start is not None and time.perf_counter() - start >= min_seconds:
            break
    if start is None or views == 0:
        raise ValueError("too few batches to time (the first one is warm-up): write more clips or use smaller batches")
    return Throughput(reader, workers, views, time.perf_counter() - start)


def raw_loader(root: Path, image_size: tuple[int, int], clip_len: int, batch_size: int, workers: int) -> DataLoader:
    dataset = EgoBody3MDataset(EgoBody3MConfig(root=str(root), rig_file=str(root / RIG_FILE),
                                               splits_file=str(root / "splits.json"), image_size=image_size,
                                               clip_len=clip_len))
    return DataLoader(dataset, batch_size=batch_size, num_workers=workers, collate_fn=collate_batches,
                      persistent_workers=workers > 0)


def shard_loader(shards: Path, batch_size: int, workers: int):
    from litdata import StreamingDataLoader

    from epfv2_zoo.data.shards import EgoShardDataset

    return StreamingDataLoader(EgoShardDataset(shards), batch_size=batch_size, num_workers=workers,
                               collate_fn=collate_batches, persistent_workers=workers > 0)


def format_table(rows: list[Throughput]) -> str:
    """Markdown: each row beside the raw reader with the same workers (the ratio)."""
    raw = {r.workers: r for r in rows if r.reader == "raw folder"}
    lines = ["| reader | workers | views/s | views/s per core | paper steps/s (1,024 views) | x raw reader |",
             "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        ratio = r.views_per_s / raw[r.workers].views_per_s if r.workers in raw else float("nan")
        lines.append(f"| {r.reader} | {r.workers} | {r.views_per_s:,.0f} | {r.views_per_s_per_core:,.0f} | "
                     f"{r.paper_steps_per_s:.3f} | {ratio:.1f} |")
    return "\n".join(lines)


def measure(sequences: int, frames: int, clip_len: int, batch_size: int, workers: tuple[int, ...],
            image_size: tuple[int, int], image_format: str = "raw", scale: float = 1.0, seconds: float = 5.0,
            log: Callable[[str], None] = print) -> list[Throughput]:
    """Write the native-size folder and its shards in a temporary folder, then time both readers with every worker
    count (module docstring)."""
    from epfv2_zoo.data.shards import ShardSource, prepare_shards

    with tempfile.TemporaryDirectory() as tmp:
        log(f"writing {sequences} sequences at EgoBody3M's native sizes x {scale} and their shards")
        root = write_native_size_dataset(Path(tmp) / "egobody3m", sequences, frames, scale)
        config = EgoBody3MConfig(root=str(root), rig_file=str(root / RIG_FILE), splits_file=str(root / "splits.json"),
                                 image_size=image_size, clip_len=clip_len)
        shards = Path(tmp) / "shards"
        prepare_shards(ShardSource("egobody3m", config), shards, num_workers=max(1, *workers), progress=False,
                       image_format=image_format)
        rows = []
        for n in workers:
            rows.append(time_loader(raw_loader(root, image_size, clip_len, batch_size, n), "raw folder", n, seconds))
            rows.append(time_loader(shard_loader(shards, batch_size, n), f"shards ({image_format})", n, seconds))
            log(f"workers {n}: raw {rows[-2].views_per_s:,.0f} views/s, shards {rows[-1].views_per_s:,.0f}")
    return rows


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sequences", type=int, default=2, help="synthetic sequences written (default 2)")
    parser.add_argument("--frames", type=int, default=64, help="frames per sequence (default 64)")
    parser.add_argument("--clip-len", type=int, default=16, help="frames per clip (default 16)")
    parser.add_argument("--batch-size", type=int, default=1, help="clips per batch (default 1)")
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2],
                        help="loader worker counts (default 0 1 2)")
    parser.add_argument("--format", choices=("raw", "jpeg"), default="raw", help="shard image format (default raw)")
    parser.add_argument("--scale", type=float, default=1.0, help="native camera sizes x this (smoke runs; default 1)")
    parser.add_argument("--seconds", type=float, default=5.0,
                        help="time each reader at least this long, in whole epochs (default 5)")
    parser.add_argument("--out", type=Path, default=None, help="also write the table as a markdown results page")


def command_line(args: argparse.Namespace) -> str:
    """The command that reproduces this run, every setting spelt out (the page records it)."""
    h, w = args.image_size or PAPER_IMAGE_SIZE
    flags = ["--sequences", args.sequences, "--frames", args.frames, "--clip-len", args.clip_len, "--batch-size",
             args.batch_size, "--workers", *args.workers, "--image-size", h, w, "--format", args.format, "--scale",
             args.scale, "--seconds", args.seconds] + ([] if args.out is None else ["--out", args.out])
    return f"{args._bench_prog} {shlex.join(str(f) for f in flags)}"


def run(args: argparse.Namespace) -> int:
    """``epfv2 bench loader-throughput``: print the table with the CPU's features; ``--out`` also writes the page."""
    size = tuple(args.image_size or PAPER_IMAGE_SIZE)
    rows = measure(args.sequences, args.frames, args.clip_len, args.batch_size, tuple(args.workers), size, args.format,
                   args.scale, args.seconds, log=progress_log(args.quiet))
    table = format_table(rows)
    header = (f"{cpu.describe()}\nData: {args.sequences} sequences x {args.frames} frames, 4 views at EgoBody3M's "
              f"native sizes x {args.scale}, clips of {args.clip_len} frames, batch {args.batch_size}, training size "
              f"{size[0]}x{size[1]}")
    print(header)
    print(table)
    if args.out is not None:
        args.out.write_text(f"# Loader throughput: raw EgoBody3M folder reader vs litdata shards\n\n"
                            f"Produced by `{command_line(args)}` (one run; every ratio is within it).\n\n"
                            f"```\n{header}\n```\n\n{table}\n")
    return 0
