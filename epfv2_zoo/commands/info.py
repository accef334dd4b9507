"""``epfv2 info --model NAME``: parameters per part and FLOPs per frame, next to the paper's figures; for EPFv2 and
EPFv1 models also the supplementary's three-way attention table (``--attention`` prints that table alone).

``--list`` lists the architectures, ``--zoo`` the model-zoo table, ``--recipes`` the training recipes and overlays
with their one-line purpose (the first comment line of each file). ``NAME`` as a positional is the old spelling
(kept, with a notice).
"""

from __future__ import annotations

import argparse

from epfv2_zoo.commands.flags import add_image_size, add_model, image_size


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_model(parser, help="registered architecture name, e.g. epfv2-r18 (see `epfv2 info --list`)",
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
    overrides = {}
    if args.image_size:
        size = image_size(args, get_config(args.model).image_size)
        overrides = {"image_size": size}
    model = create_model(args.model, **overrides)
    print(summarize(model, flops=not args.no_flops))
    if model.cfg.architecture in ("epfv2", "epfv1"):
        from epfv2_zoo.models.attention_table import attention_table

        print("\n" + attention_table())
    return 0
