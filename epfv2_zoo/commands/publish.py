"""``epfv2 publish CHECKPOINT --name NAME --repo-id ORG/NAME``: a training checkpoint -> a Hub repo folder.

Writes config.json, model.safetensors (the student only), rig.json and the model card README.md to ``--out``;
``--install`` also installs the folder into the local Hugging Face cache (``epfv2_zoo.load(NAME)`` then works
offline); ``--push`` creates the Hub repo and uploads the folder in one commit, then prints the lines to pin in
``model_cards/<NAME>.yaml``.

No ``--device``: publishing runs no network (the weights are read on the CPU and written out, in float32 or --dtype).
``--quiet`` leaves out huggingface_hub's upload progress bars (``--push``); the files written are listed all the same.
The input is a checkpoint file or folder, not weights ``--model`` names: ``--name`` is the weight name it is published
as.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from epfv2_zoo.commands.flags import add_quiet


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = ("no --device: publishing runs no network (the weights are read on the CPU and written out, in "
                     "float32 or --dtype)")
    parser.add_argument("checkpoint", help="Lightning checkpoint written by `epfv2 fit` (.ckpt), or a published repo "
                                           "folder to republish (e.g. with --metrics-file of a new measurement)")
    parser.add_argument("--name", required=True, help="weight name (a record in model_cards/, or your own)")
    parser.add_argument("--repo-id", required=True, help="Hub repo id ORG/NAME")
    parser.add_argument("--out", default=None, help="output folder (default: ./published/NAME)")
    parser.add_argument("--metrics-file", default=None,
                        help="JSON with measured metrics: {name: number} or {\"values\": {...}, \"dataset\": ..., "
                             "\"command\": ...} (replaces the checkpoint's metrics)")
    parser.add_argument("--metrics-dataset", default=None, help="what the metrics were measured on")
    parser.add_argument("--metrics-command", default=None, help="the command that measured the metrics")
    parser.add_argument("--training-data", default=None, help="what it was trained on (default: the record's)")
    parser.add_argument("--teacher", default=None, help="ALS students: the teacher's weight name")
    parser.add_argument("--rig", default=None, help="rig file (.json/.yaml) when the checkpoint has none")
    parser.add_argument("--run-config", default=None,
                        help="the run's LightningCLI config.yaml, for checkpoints that do not carry it")
    # no argparse choices: they live in epfv2_zoo.hub.repo_config (WEIGHTS_DTYPES), which `epfv2 --help` must not
    # import (it brings torch); publish names them on a wrong value
    parser.add_argument("--dtype", default=None,
                        help="how model.safetensors stores the weights: float16 halves the file, and load() casts "
                             "them back to float32 (default: the input's: float32 for a checkpoint, a folder's own). "
                             "Measure the card's metrics on the folder written, then republish it with them")
    parser.add_argument("--install", action="store_true", help="install the folder into the local HF cache")
    parser.add_argument("--bundle", action="store_true",
                        help="print the record lines that ship the folder inside the package (status: bundled)")
    parser.add_argument("--push", action="store_true", help="create the Hub repo and upload it in one commit")
    parser.add_argument("--private", action="store_true", help="with --push: create a private repo")
    add_quiet(parser, help="with --push: no upload progress bars (huggingface_hub's) on stderr")


def read_metrics_file(path: str):
    """A :class:`~epfv2_zoo.hub.repo_config.MetricsInfo` from a metrics JSON: ``{name: number}``, or the object
    ``epfv2 evaluate --out`` writes (``values`` plus ``dataset``, ``command``, ``baselines``, ``units``, ``split``)."""
    from epfv2_zoo.hub.repo_config import MetricsInfo

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"cannot read metrics file {path}: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object")
    if "values" not in data:
        return data  # {name: number}: the dataset and command come from the options
    allowed = {"values", "dataset", "command", "baselines", "units", "split"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; allowed: {', '.join(sorted(allowed))}")
    return MetricsInfo(**data)


def run(args: argparse.Namespace) -> int:
    from epfv2_zoo.geometry.rig import Rig
    from epfv2_zoo.hub.local_repo import folder_commit, install_to_cache
    from epfv2_zoo.hub.publish import publish_checkpoint, push_folder, record_update

    out = Path(args.out or Path("published") / args.name)
    folder = publish_checkpoint(
        args.checkpoint, out, args.name, rig=Rig.load(args.rig) if args.rig else None,
        metrics=read_metrics_file(args.metrics_file) if args.metrics_file else None,
        metrics_dataset=args.metrics_dataset, metrics_command=args.metrics_command,
        training_data=args.training_data, teacher=args.teacher, repo_id=args.repo_id, bundle=args.bundle,
        run_config=Path(args.run_config).read_text() if args.run_config else None, weights_dtype=args.dtype)
    print(f"wrote {folder.path}: " + ", ".join(f"{f} (sha256 {h[:12]})" for f, h in folder.sha256.items()))
    if args.install:
        commit = install_to_cache(folder.path, args.repo_id)
        print(f"installed into the local Hugging Face cache as {args.repo_id}@main (local commit {commit})")
    if args.bundle:
        print(f"to ship it inside the package as {args.name!r}, put the folder at epfv2_zoo/weights/{args.name} and "
              f"these lines in model_cards/{args.name}.yaml:")
        print(record_update(folder, folder_commit(folder.path), status="bundled"))
    if args.push:
        commit = push_folder(folder.path, args.repo_id, private=args.private or None)  # --quiet: epfv2_zoo.cli
        print(f"pushed {args.repo_id} in one commit {commit}; pin it in model_cards/{args.name}.yaml:")
        print(record_update(folder, commit))
    return 0
