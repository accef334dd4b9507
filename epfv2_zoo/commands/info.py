"""``epfv2 info NAME``: parameters per part and FLOPs per frame, next to the paper's figures."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", help="registered architecture name (see `epfv2 info --list`)", nargs="?")
    parser.add_argument("--list", action="store_true", help="list the registered architectures and exit")
    parser.add_argument("--zoo", action="store_true",
                        help="print the model-zoo table (every weight record: status, test metrics, card) and exit")
    parser.add_argument("--height", type=int, default=None, help="input height (default: the config's)")
    parser.add_argument("--width", type=int, default=None, help="input width (default: the config's)")
    parser.add_argument("--no-flops", action="store_true", help="skip the FLOP count (faster for large models)")


def run(args: argparse.Namespace) -> int:
    from epfv2_zoo.models.summary import summarize
    from epfv2_zoo.models.registry import create_model, get_config, list_models

    if args.zoo:
        from epfv2_zoo.hub.zoo_table import zoo_table

        print(zoo_table())
        return 0
    if args.list or not args.name:
        print("\n".join(list_models()))
        return 0
    overrides = {}
    if args.height or args.width:
        h, w = get_config(args.name).image_size
        size = (args.height or h, args.width or w)
        overrides = {"image_size": size, "backbone__image_size": size}
    model = create_model(args.name, **overrides)
    print(summarize(model, flops=not args.no_flops))
    return 0
