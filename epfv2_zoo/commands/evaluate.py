"""``epfv2 evaluate --model WEIGHTS``: score weights on the synthetic test split beside the blank-image probe and the
mean pose.

``--split held_out --held-out-kinds crawl,jump`` scores motion kinds the training split never held instead
(``--motion-kinds wide`` also changes the repertoire of the test and training splits).

``WEIGHTS`` (``--model``; the old positional spelling still works, with a notice) is a weight name
(``epfv2-small.synth``), ``hf-hub:org/repo[@rev]``, a repo folder, or a training checkpoint (``.ckpt``). The data
come from the recipe it was trained with (``config.json``'s ``training.recipe``, or
``--recipe``), which must train on the synthetic rig. Prints one table (cm, headset frame) and, with ``--out``,
writes the JSON that ``epfv2 publish --metrics-file`` puts on a model card. ``--device``
(:mod:`epfv2_zoo.commands.device`) is where the network runs.
"""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path

from epfv2_zoo.commands.device import add_device, resolve_device
from epfv2_zoo.commands.flags import add_model, add_quiet, require_model

#: What ``--model`` takes.
WEIGHTS = "a weight name (epfv2-small.synth), hf-hub:org/repo[@rev], a repo folder or a training checkpoint (.ckpt)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_model(parser, help=f"the weights to score: {WEIGHTS}", old_positional="WEIGHTS")
    parser.add_argument("--recipe", default=None,
                        help="recipe (name or file) whose synthetic data to use (default: the one it was trained with)")
    parser.add_argument("--test-sequences", type=int, default=None,
                        help="evaluate on the first N sequences of the split, N >= 2 (default: the recipe's test "
                             "count)")
    parser.add_argument("--split", choices=("test", "held_out"), default="test",
                        help="the test split, or the held_out split of --held-out-kinds (default: test)")
    parser.add_argument("--motion-kinds", default=None,
                        help="motion repertoire of the data: classic, wide or a comma list (default: the recipe's)")
    parser.add_argument("--held-out-kinds", default=None,
                        help="comma list of motion kinds left out of training and making up the held_out split "
                             "(default: the recipe's)")
    parser.add_argument("--limb-layers", action=argparse.BooleanOptionalAction, default=None,
                        help="motion with (or, --no-limb-layers, without) arm and leg layers the headset does not "
                             "announce (default: the recipe's); --no-limb-layers --motion-kinds classic is the "
                             "standard split the bundled epfv2-small.synth was trained on")
    parser.add_argument("--batch-size", type=int, default=None,
                        help="sequences streamed together (default: the recipe's eval batch size)")
    parser.add_argument("--out", default=None,
                        help="JSON file to write the rows to, in cm (the --metrics-file of epfv2 publish)")
    add_device(parser)
    add_quiet(parser, old_no_progress=True)


def load_weights(target: str, device="cpu"):
    """``(EPFv2 in eval mode on ``device``, the recipe it was trained with or None)`` for a weight name, Hub id, folder
    or .ckpt."""
    from epfv2_zoo.hub.load import load

    if target.endswith(".ckpt"):
        from epfv2_zoo.hub.publish import read_checkpoint
        from epfv2_zoo.hub.repo_config import inference_config
        from epfv2_zoo.models.build import build_epfv2

        if not Path(target).is_file():
            raise FileNotFoundError(f"no checkpoint file {target}")
        ckpt = read_checkpoint(target)
        model = build_epfv2(inference_config(ckpt.model_config))
        model.load_state_dict(ckpt.state_dict, strict=True)
        model.default_rig = ckpt.rig
        return model.to(device).eval(), ckpt.recipe
    model = load(target, map_location=device)
    return model, model.hub_info.config.training.recipe


def run(args: argparse.Namespace) -> int:
    from epfv2_zoo.evaluation.synthetic import evaluate_synthetic, synthetic_config_of_recipe, table, with_motion

    weights = require_model(args, WEIGHTS)
    model, trained_with = load_weights(weights, resolve_device(args.device))
    recipe = args.recipe or trained_with
    if recipe is None:
        raise ValueError(f"{weights} records no training recipe: pass --recipe")
    data_cfg, eval_batch = synthetic_config_of_recipe(recipe)
    held_out = None
    if args.held_out_kinds is not None:
        held_out = tuple(k.strip() for k in args.held_out_kinds.split(",") if k.strip())
    data_cfg = with_motion(data_cfg, args.motion_kinds, held_out, args.limb_layers)
    evaluation = evaluate_synthetic(model, data_cfg, recipe=recipe, test_sequences=args.test_sequences,
                                    batch_size=args.batch_size or eval_batch, progress=not args.quiet,
                                    split=args.split)
    options = [("--recipe", args.recipe), ("--split", None if args.split == "test" else args.split),
               ("--motion-kinds", args.motion_kinds), ("--held-out-kinds", args.held_out_kinds),
               ("--test-sequences", args.test_sequences)]
    layers = {None: [], True: ["--limb-layers"], False: ["--no-limb-layers"]}[args.limb_layers]
    evaluation.command = " ".join(["epfv2 evaluate --model", shlex.quote(weights)]
                                  + [f"{flag} {shlex.quote(str(value))}" for flag, value in options if value] + layers)
    print(f"{weights} on {evaluation.dataset}:")
    print(table(evaluation))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(evaluation.to_dict(), indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0
