"""Does a model look at its images? Test error with real, blank and other clips' images, beside the mean pose.

Builds a recipe's model and DataModule through the same LightningCLI parser as ``epfv2 fit`` (so ``init_from``,
``encoder_from`` and the view-count adaptation apply as in training), optionally loads a Lightning checkpoint's
weights (``--ckpt``), and prints ``epfv2_zoo.evaluation.baselines.image_probe_metrics`` on the recipe's test clips plus the
mean-training-pose row. A model whose ``blank`` row is close to its ``real`` row predicts from the headset trajectory
alone; the gap between them is what its image pathway contributes.

Run: ``.venv/bin/python benchmarks/image_reliance.py [--ckpt PATH] [--json OUT] --config recipes/<recipe>.yaml
[more LightningCLI arguments]`` (the script's own options come first).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

KEYS = ("mpjpe", "mpjve", "mpjpe/wrists", "mpjpe/legs", "mpjpe/feet")


def table(rows: dict[str, dict[str, float]]) -> str:
    """Markdown table, one row per probe, the metrics of ``KEYS``."""
    lines = ["| images | " + " | ".join(KEYS) + " |", "|" + "---|" * (len(KEYS) + 1)]
    lines += [f"| {name} | " + " | ".join(f"{row[k]:.2f}" for k in KEYS) + " |" for name, row in rows.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    from epfv2_zoo.hub.publish import read_checkpoint
    from epfv2_zoo.evaluation.baselines import image_probe_metrics, mean_pose_metrics
    from epfv2_zoo.train.cli import lightning_cli

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], add_help=False)
    parser.add_argument("--ckpt", default=None, help="Lightning checkpoint whose weights are evaluated")
    parser.add_argument("--json", default=None, help="also write the rows to this JSON file")
    parser.add_argument("-h", "--help", action="store_true")
    args, rest = parser.parse_known_args(list(sys.argv[1:] if argv is None else argv))
    if args.help or not rest:
        print(__doc__)
        return {}
    cli = lightning_cli(rest, run=False)
    dm, module = cli.datamodule, cli.model
    if args.ckpt:  # the network's weights, through the same weights-only reader as `epfv2 publish`
        module.model.load_state_dict(read_checkpoint(args.ckpt).state_dict, strict=True)
    units = module.hparams.get("metric_units", "cm")
    test = dm.dataset("test")
    rows = image_probe_metrics(module.model, test, units=units)
    rows["mean training pose (no input)"] = mean_pose_metrics(dm.dataset("train"), test, module.model.skeleton,
                                                              units=units)
    print(f"test split, {len(test)} clips, {units}" + (f", weights {args.ckpt}" if args.ckpt else "") + ":")
    print(table(rows))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"ckpt": args.ckpt, "args": rest, "rows": rows}, indent=2) + "\n")
    return rows


if __name__ == "__main__":
    main()
