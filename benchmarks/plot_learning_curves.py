"""Plot the validation curves of training runs from their TensorBoard logs (one panel per metric, one line per run).

Run: ``.venv/bin/python benchmarks/plot_learning_curves.py --out docs/results/weights_curves.png
--run "stage 1, MobileNetV4-S=runs/synthetic_heatmap_mnv4s" --run "stage 2, MobileNetV4-S=runs/synthetic_mnv4s"``.
Each ``--run LABEL=DIR`` reads every ``DIR/lightning_logs/*/events.*`` file (a resumed run continues in a new
version folder; later versions win on a repeated step). ``--metrics`` picks the scalar tags (default: the heatmap
stage's 2D error and the pose stage's MPJPE, overall and on the wrists); a run without a tag leaves that panel.
"""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_METRICS = ("val/error_2d_px", "val/mpjpe", "val/mpjpe/wrists")
UNITS = {"val/error_2d_px": "px", "val/mpjpe": "cm", "val/mpjpe/wrists": "cm"}


def read_scalars(run_dir: Path, tags: tuple[str, ...]) -> dict[str, list[tuple[int, float]]]:
    """``{tag: [(step, value)]}`` of a run folder's TensorBoard logs, sorted by step."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = sorted(run_dir.glob("lightning_logs/*/events.*"), key=lambda p: (p.parent.name, p.name))
    if not files:
        raise FileNotFoundError(f"no TensorBoard event files under {run_dir}/lightning_logs")
    curves: dict[str, dict[int, float]] = {}
    for path in files:
        events = EventAccumulator(str(path), size_guidance={"scalars": 0})
        events.Reload()
        for tag in set(tags) & set(events.Tags()["scalars"]):
            curves.setdefault(tag, {}).update({e.step + 1: e.value for e in events.Scalars(tag)})
    return {tag: sorted(points.items()) for tag, points in curves.items()}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", action="append", required=True, metavar="LABEL=DIR", help="a run folder and its label")
    parser.add_argument("--metrics", nargs="+", default=list(DEFAULT_METRICS), help="scalar tags, one panel each")
    parser.add_argument("--out", required=True, help="the PNG to write")
    parser.add_argument("--title", default="validation curves")
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = []
    for item in args.run:
        label, sep, folder = item.partition("=")
        if not sep:
            parser.error(f"--run takes LABEL=DIR, got {item!r}")
        runs.append((label, read_scalars(Path(folder), tuple(args.metrics))))
    fig, axes = plt.subplots(1, len(args.metrics), figsize=(4.2 * len(args.metrics), 3.4), squeeze=False)
    for ax, tag in zip(axes[0], args.metrics):
        for label, curves in runs:
            if tag in curves:
                steps, values = zip(*curves[tag])
                ax.plot(steps, values, marker="o", label=label)
                ax.annotate(f"{values[-1]:.2f}", (steps[-1], values[-1]), textcoords="offset points", xytext=(4, 4))
        ax.set_title(tag)
        ax.set_xlabel("optimiser step")
        ax.set_ylabel(UNITS.get(tag, ""))
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(args.title)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
