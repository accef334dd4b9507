"""How far does a model get beyond its training motions? MPJPE on three synthetic test sets, beside the mean pose.

For each of the given weights (a name, ``hf-hub:`` id, folder or ``.ckpt``, as ``epfv2 evaluate`` takes them) and
the data config of ``--recipe`` (default ``synthetic_small``), measures with ``epfv2_zoo.evaluation.synthetic``:

* ``standard``: the recipe's own test split (the classic motion of the bundled weights);
* ``in-kind``: the test split of the wide motion without the held-out kinds;
* ``held-out``: the ``held_out`` split, made only of ``--held-out-kinds`` (never in any model's training here).

Every model sees the same clips (same seeds, subjects, scenes); the mean-pose rows come from each set's own training
split. Prints one markdown table (cm, headset frame) and, with ``--json``, writes every row.

Run: ``.venv/bin/python benchmarks/motion_generalisation.py epfv2-small-synth runs/synthetic_small_wide/checkpoints/last.ckpt``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(argv: list[str] | None = None) -> dict:
    from tqdm.auto import tqdm

    from epfv2_zoo.evaluation.synthetic import MEAN_POSE, evaluate_synthetic, synthetic_config_of_recipe, with_motion
    from epfv2_zoo.commands.evaluate import load_weights

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("weights", nargs="+", help="weights to compare")
    parser.add_argument("--recipe", default="synthetic_small", help="recipe whose synthetic data config to use")
    parser.add_argument("--held-out-kinds", default="crawl,jump", help="comma list of held-out motion kinds")
    parser.add_argument("--json", default=None, help="also write every row to this JSON file")
    args = parser.parse_args(argv)
    held_out = tuple(k.strip() for k in args.held_out_kinds.split(",") if k.strip())
    base, batch_size = synthetic_config_of_recipe(args.recipe)
    sets = {"standard": (base, "test"),
            "in-kind": (with_motion(base, "wide", held_out), "test"),
            "held-out": (with_motion(base, "wide", held_out), "held_out")}
    results: dict[str, dict[str, dict]] = {}
    jobs = [(w, s) for w in args.weights for s in sets]
    models = {w: load_weights(w)[0] for w in args.weights}
    for weights, name in tqdm(jobs, desc="motion generalisation", unit="set"):
        cfg, split = sets[name]
        ev = evaluate_synthetic(models[weights], cfg, recipe=args.recipe, batch_size=batch_size, progress=False,
                                split=split)
        results.setdefault(weights, {})[name] = {"mpjpe": ev.values["mpjpe"], "pa_mpjpe": ev.values["pa_mpjpe"],
                                                 "blank": ev.baselines["blank images"]["mpjpe"],
                                                 "mean_pose": ev.baselines[MEAN_POSE]["mpjpe"], "dataset": ev.dataset}
    cols = list(sets)
    lines = ["| MPJPE, cm | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for weights, row in results.items():
        lines.append(f"| {weights} | " + " | ".join(f"{row[c]['mpjpe']:.2f}" for c in cols) + " |")
        lines.append("| ... with blank images | " + " | ".join(f"{row[c]['blank']:.2f}" for c in cols) + " |")
    first = results[args.weights[0]]
    lines.append("| mean training pose | " + " | ".join(f"{first[c]['mean_pose']:.2f}" for c in cols) + " |")
    print(f"held-out kinds: {', '.join(held_out)}; sets:")
    for c in cols:
        print(f"- {c}: {first[c]['dataset']}")
    print("\n".join(lines))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return results


if __name__ == "__main__":
    main()
