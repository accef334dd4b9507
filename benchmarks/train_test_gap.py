"""A stage-2 checkpoint's error on clips of its own training split beside the test split: whether a joint it misses
is over-fitted (low on training clips) or never learnt (high on both).

Run: ``.venv/bin/python benchmarks/train_test_gap.py CKPT [--clips 24] [--joints wrist]``. Scores ``--clips`` clips
spread evenly over each split of the checkpoint's recipe (rendered at the model's input size), batch forward (not
streamed, unlike ``epfv2 evaluate``), and prints per split the MPJPE over all joints and over the joints whose name
contains ``--joints``, for the refined pose and for the proposal stage, beside the same joints' error of the split's
own mean pose over those clips (cm, headset frame). A second line per split breaks the refined error of those joints
down by how many views see the joint (``visibility``: in front of the camera and inside the image), with each count's
share of the joint-frames: a joint missed as widely where every view sees it as where none does is not limited by
the cameras.
"""

from __future__ import annotations

import argparse


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    import torch

    from epfv2_zoo.commands.evaluate import load_weights
    from epfv2_zoo.data.batch import collate_batches
    from epfv2_zoo.data.synthetic import SyntheticEgoDataset
    from epfv2_zoo.evaluation.synthetic import synthetic_config_of_recipe

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="a stage-2 training checkpoint (.ckpt) of a synthetic recipe")
    parser.add_argument("--clips", type=int, default=24, help="clips per split (default 24)")
    parser.add_argument("--joints", default="wrist", help="name part of the joints to single out (default wrist)")
    args = parser.parse_args(argv)
    model, recipe = load_weights(args.checkpoint)
    cfg, _ = synthetic_config_of_recipe(recipe)
    chosen = [i for i, name in enumerate(model.skeleton.joint_names) if args.joints in name]
    if not chosen:
        raise SystemExit(f"no joint name contains {args.joints!r}; names: {model.skeleton.joint_names}")
    rows: dict[str, dict[str, float]] = {}
    for split in ("train", "test"):
        data = SyntheticEgoDataset(cfg, split)
        picks = torch.linspace(0, len(data) - 1, min(args.clips, len(data))).long().tolist()
        refined, proposal, truth, seen = [], [], [], []
        with torch.no_grad():
            for start in range(0, len(picks), 4):
                batch = collate_batches([data[i] for i in picks[start:start + 4]])
                out = model(batch)
                refined.append(out.joints_headset.flatten(0, 1))
                proposal.append(out.proposal.flatten(0, 1))
                truth.append(batch.joints_headset.flatten(0, 1))
                seen.append(batch.visibility.sum(dim=2).flatten(0, 1))  # (B*T, J): views that see each joint
        target = torch.cat(truth)
        errors = {"refined": (torch.cat(refined) - target).norm(dim=-1) * 100,
                  "proposal": (torch.cat(proposal) - target).norm(dim=-1) * 100,
                  "mean pose": (target.mean(0, keepdim=True) - target).norm(dim=-1) * 100}
        rows[split] = {f"{kind} {part}": float((err if part == "all" else err[:, chosen]).mean())
                       for kind, err in errors.items() for part in ("all", args.joints)}
        print(f"{split:5s} ({len(picks)} clips): " + ", ".join(f"{k} {v:.2f}" for k, v in rows[split].items()))
        views, chosen_refined = torch.cat(seen)[:, chosen], errors["refined"][:, chosen]
        by_views = []
        for count in range(int(views.max()) + 1):
            mask = views == count
            if mask.any():
                share = 100 * float(mask.float().mean())
                rows[split][f"refined {args.joints}, seen in {count} views"] = float(chosen_refined[mask].mean())
                by_views.append(f"{count} views ({share:.0f}%) {float(chosen_refined[mask].mean()):.2f}")
        print(f"{'':5s} refined {args.joints} by the views that see it: " + ", ".join(by_views))
    return rows


if __name__ == "__main__":
    main()
