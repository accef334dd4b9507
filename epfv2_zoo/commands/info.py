"""``epfv2 info --model NAME``: parameters per part and FLOPs per frame, next to the paper's figures; for EPFv2 and
EPFv1 models also the supplementary's three-way attention table (``--attention`` prints that table alone).

``--list`` lists the architectures, ``--zoo`` the model-zoo table, ``--recipes`` the training recipes and overlays
with their one-line purpose (the first comment line of each file). ``NAME`` as a positional is the old spelling
(kept, with a notice).

The FLOP count runs the network once (a zero frame, torch's FLOP counter) on ``--device``
(:mod:`epfv2_zoo.commands.device`): seconds for a ResNet, half a minute for a ViT-L on a CPU, so a status line on
stderr says so while it runs (``--quiet`` leaves it out). The counts are the device's: torch's counter sees fused
attention (``scaled_dot_product_attention``, a ViT backbone's) on CUDA but not on the CPU, where it counts 0 for it.
``--list``, ``--zoo``, ``--recipes``, ``--attention`` and ``--no-flops`` run no network.
"""

from __future__ import annotations

import argparse
import sys

from epfv2_zoo.commands.device import add_device, resolve_device
from epfv2_zoo.commands.flags import add_image_size, add_model, add_quiet, image_size


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_model(parser, help="registered architecture name, e.g. epfv2-r18 (see `epfv2 info --list`), or a weight name "
                           "(epfv2-mnv4s.synth: its architecture with the weight's overrides, e.g. its input size)",
              old_positional="NAME")
    parser.add_argument("--list", action="store_true", help="list the registered architectures and exit")
    parser.add_argument("--zoo", action="store_true",
                        help="print the model-zoo table (every weight record: status, test metrics, card) and exit")
    parser.add_argument("--recipes", action="store_true",
                        help="list the training recipes (`epfv2 fit --config NAME`) and overlays with their purpose "
                             "and exit")
    add_image_size(parser, help="input image size in pixels, height and width (default: the config's)",
                   old_height_width=True)
    parser.add_argument("--no-flops", action="store_true", help="skip the FLOP count (faster for large models)")
    parser.add_argument("--attention", action="store_true",
                        help="print the supplementary's table of the three spatial attention modules (EPFv1 "
                             "deformable, 16-query standard, EPFv2's 1 query) from the built layers and exit")
    add_device(parser, help="where the FLOP count's one forward runs: auto (default: the first CUDA GPU when there is "
                            "one, else the CPU), cpu, cuda or cuda:N (torch's counter sees fused attention on CUDA "
                            "only)")
    add_quiet(parser, help="no status line on stderr while the FLOPs are counted")


def purpose(path) -> str:
    """The first comment line of a recipe file, without its ``#`` (empty when the file starts with none)."""
    for line in path.read_text().splitlines():
        if line.strip():
            return line.strip()[1:].strip() if line.lstrip().startswith("#") else ""
    return ""


def recipes_table() -> str:
    """Every packaged recipe and overlay with its purpose, one a line (what ``epfv2 fit --config NAME`` takes)."""
    from epfv2_zoo.recipes import list_overlays, list_recipes, recipe_path

    names = list_recipes() + list_overlays()
    width = max(len(n) for n in names)
    lines = ["recipes (epfv2 fit --config NAME; overlays/<name> go on top as a later --config):"]
    lines += [f"  {name:<{width}}  {purpose(recipe_path(name))}" for name in names]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from epfv2_zoo.models.summary import summarize
    from epfv2_zoo.models.registry import create_model, get_config, list_models

    device = resolve_device(args.device)  # a device this machine lacks: one line, whatever is asked
    if args.zoo:
        from epfv2_zoo.hub.zoo_table import zoo_table

        print(zoo_table())
        return 0
    if args.recipes:
        print(recipes_table())
        return 0
    if args.attention:
        from epfv2_zoo.models.attention_table import attention_table

        print(attention_table())
        return 0
    if args.list or not args.model:
        print("\n".join(list_models()))
        return 0
    architecture, overrides = args.model, {}
    if args.model not in list_models():  # a weight name: what its record builds (UnknownModelError when neither)
        from epfv2_zoo.hub.records import get_record

        record = get_record(args.model)
        architecture, overrides = record.architecture, dict(record.overrides)
    if args.image_size:
        overrides["image_size"] = image_size(args, get_config(architecture, **overrides).image_size)
    model = create_model(architecture, **overrides)
    if not args.no_flops:
        if not args.quiet:
            h, w = model.cfg.image_size
            print(f"[info] counting the FLOPs of {args.model}: one forward of a zero frame ({model.cfg.num_views} "
                  f"views of {h}x{w}) on {device} ...", file=sys.stderr, flush=True)
        print(summarize(model.to(device), flops=True))
    else:
        print(summarize(model, flops=False))
    if model.cfg.architecture in ("epfv2", "epfv1"):
        from epfv2_zoo.models.attention_table import attention_table

        print("\n" + attention_table())
    return 0
