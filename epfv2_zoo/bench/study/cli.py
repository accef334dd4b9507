"""``epfv2 bench ablations`` and ``python benchmarks/ablations.py``: run the ablation study, write its report.

``--quick`` picks :data:`~epfv2_zoo.bench.study.definition.QUICK_BUDGET` (else ``DEFAULT_BUDGET``); ``--seeds``,
``--steps`` and ``--only`` narrow it; ``--encoder`` points at the heatmap encoder; ``--report-only`` rebuilds the
report from the finished runs under ``--out``;
``--list`` prints the variants as built. The module follows the zoo commands' contract (``HELP``,
``add_arguments``, ``run``); ``--device`` (where every run trains and tests; ``--accelerator`` is its old spelling)
and ``--quiet`` (no per-run lines on stderr, no Lightning step bar) are the shared flags of :data:`GRAMMAR`.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
from pathlib import Path

from epfv2_zoo.bench.progress import progress_log
from epfv2_zoo.bench.study.definition import (DEFAULT_BUDGET, MEAN_POSE, QUICK_BUDGET, Study, paper_study,
                                              result_path, run_specs)
from epfv2_zoo.bench.study.report import write_report
from epfv2_zoo.bench.study.runner import execute, train_and_evaluate

HELP = ("The paper's Tables 1 and 2 in miniature on the synthetic rig (EPFv2 against EPFv1 and the EgoBody3M LSTM, "
        "components, ALS, sequence length) beside the paper.")
GRAMMAR = {"device": "where every run trains and tests: auto (default: the first CUDA GPU when there is one, else the "
                     "CPU), cpu, cuda or cuda:N",
           "quiet": "no per-run progress lines on stderr and no Lightning step bar (the report is printed all the "
                    "same)"}
#: Old flags of this benchmark that became a shared one: old flag -> (the shared flag's ``GRAMMAR`` key, old value ->
#: new value); ``--accelerator`` took Lightning's names.
OLD_SPELLINGS = {"--accelerator": ("device", {"cpu": "cpu", "gpu": "cuda", "cuda": "cuda", "auto": "auto"})}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="the smoke budget (QUICK_BUDGET: one seed, 300 steps)")
    parser.add_argument("--out", default="runs/ablations", help="results folder (default runs/ablations)")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="model seeds (default: the budget's)")
    parser.add_argument("--steps", type=int, default=None, help="optimiser steps per run (default: the budget's)")
    parser.add_argument("--only", nargs="+", default=None, metavar="VARIANT", help="run only these variants")
    parser.add_argument("--encoder", default=None, metavar="CKPT",
                        help="the heatmap-pre-trained encoder every run loads (default: the budget's, "
                             "runs/synthetic_heatmap/checkpoints/last.ckpt, written by `epfv2 fit --config "
                             "synthetic_heatmap`)")
    parser.add_argument("--report-only", action="store_true", help="only rebuild the report from finished runs")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch CPU threads of this process (two 1-thread processes on different --seeds train "
                             "~1.4x faster in total than one 2-thread process on 2 cores)")
    parser.add_argument("--list", action="store_true",
                        help="list the variants, their overrides and the parameters per part of each, then exit")


def study_from_args(args: argparse.Namespace) -> Study:
    budget = QUICK_BUDGET if args.quick else DEFAULT_BUDGET
    if args.seeds:
        budget = dataclasses.replace(budget, seeds=tuple(args.seeds))
    if args.steps:
        budget = dataclasses.replace(budget, steps=args.steps)
    if getattr(args, "encoder", None):
        budget = dataclasses.replace(budget, encoder_from=args.encoder)
    study = paper_study(budget)
    return study.select(args.only) if args.only else study


def run(args: argparse.Namespace) -> int:
    study = study_from_args(args)
    if getattr(args, "threads", None):
        import torch

        torch.set_num_threads(int(args.threads))
    if args.list:
        from epfv2_zoo.models.registry import create_model

        for v in study.variants:
            if v.name == MEAN_POSE:
                print(f"{v.name:26s} no model: the mean training pose for every frame")
                continue
            extra = f", clip_len={v.clip_len}" if v.clip_len else ""
            extra += f", ALS lambda_2={v.als.lambda_2} pool={v.als.unlabeled_sequences}" if v.als else ""
            extra += f", schedule {dict(v.schedule)}" if v.schedule else ""
            model = create_model(v.arch or study.budget.arch, **v.model_overrides(study.budget))  # as built
            parts = " ".join(f"{k} {sum(p.numel() for p in m.parameters()):,}" for k, m in model.parts.items())
            print(f"{v.name:26s} {dict(v.overrides)}{extra}\n{'':26s} parameters: {parts}")
        return 0
    if args.report_only:
        results = {}
        for spec in run_specs(study, args.out):
            path = result_path(args.out, spec.variant, spec.seed)
            if path.exists():
                results.setdefault(spec.variant, []).append(json.loads(path.read_text()))
    else:
        runner = functools.partial(train_and_evaluate, device=args.device, progress=not args.quiet)
        results = execute(study, args.out, runner, log=progress_log(args.quiet))
    write_report(study, results, args.out)
    print((Path(args.out) / "results.md").read_text())
    return 0
