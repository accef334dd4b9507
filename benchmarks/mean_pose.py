"""The mean-pose baseline of a recipe: the test error of predicting the mean training pose for every frame.

Builds the recipe's DataModule (and model, for its skeleton and units) through the same LightningCLI parser as
``epfv2 fit``, without training, and prints the metrics of ``epfv2_zoo.evaluation.baselines.mean_pose_metrics`` on the
recipe's test clips: the floor a trained model's test numbers must be read against.

Run: ``.venv/bin/python benchmarks/mean_pose.py --config recipes/synthetic_small.yaml [more LightningCLI arguments]``
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> dict[str, float]:
    from epfv2_zoo.evaluation.baselines import mean_pose_metrics
    from epfv2_zoo.train.cli import lightning_cli

    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return {}
    cli = lightning_cli(argv, run=False)
    dm, module = cli.datamodule, cli.model
    units = module.hparams.get("metric_units", "cm")
    values = mean_pose_metrics(dm.dataset("train"), dm.dataset("test"), module.model.skeleton, units=units)
    print(f"mean-pose baseline on the test split ({units}): " + "  ".join(f"{k} {v:.2f}" for k, v in values.items()))
    return values


if __name__ == "__main__":
    main()
