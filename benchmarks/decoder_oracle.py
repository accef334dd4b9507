"""EPFv2's decoder trained on oracle tokens instead of image features: can the single pose query learn a joint (the
wrists) when every view's tokens say which joints lie where, and how far do an encoder's own heatmaps fall short?

Run: ``.venv/bin/python benchmarks/decoder_oracle.py [--recipe synthetic_mnv4s] [--steps 3000] [--heatmap CKPT]
[--refine-head kpt|param]``. The recipe's architecture and overrides build the model (``--refine-head`` replaces its
refinement head); its backbone and neck are replaced by tokens on the
backbone's token grid (stride ``image / grid``), one channel per joint, embedded to C by a trainable
Linear + LayerNorm:

* ``oracle`` (default): from the labels, ``exp(-d^2 / (2 (stride / 2)^2))`` of the distance ``d`` (px) from the token's
  centre to the joint's 2D label in that view, 0 where the joint is not visible;
* ``--heatmap CKPT``: a heatmap pre-training checkpoint's (stage 1) own predicted maps, max-pooled to the grid.

The decoder, query and heads are trained from scratch with AdamW on the L1 error (m, summed over x, y, z) of the
proposal plus the refined pose, on the recipe's synthetic training split, ``--batch-size`` clips a step; every
``--eval-every`` steps it prints the MPJPE (cm, headset frame, batch forward) over all joints and over the joints
whose name contains ``--joints``, on ``--clips`` clips spread over the test split. The image encoder costs nothing
with oracle tokens, so a run of thousands of steps takes minutes on a CPU core.
"""

from __future__ import annotations

import argparse
import time


def oracle_tokens(joints_2d, visibility, grid: tuple[int, int], stride: float):
    """Labels -> oracle tokens. ``joints_2d (..., J, 2)`` px, ``visibility (..., J)`` -> ``(..., h * w, J)``.

    Token ``(r, c)`` (row-major, as the model flattens its feature map) has its centre at pixel
    ``((c + 0.5) * stride - 0.5, (r + 0.5) * stride - 0.5)`` (pixel centres at integers).
    """
    import torch

    h, w = grid
    rows, cols = torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")
    centres = torch.stack([cols.flatten(), rows.flatten()], dim=-1).to(joints_2d.dtype)
    centres = (centres + 0.5) * stride - 0.5  # (L, 2) u, v
    d2 = (centres[:, None, :] - joints_2d[..., None, :, :]).pow(2).sum(-1)  # (..., L, J)
    return torch.exp(-d2 / (2 * (stride / 2) ** 2)) * visibility[..., None, :].to(d2.dtype)


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    import torch
    import torch.nn.functional as F
    from torch import nn
    from torch.utils.data import DataLoader

    from epfv2_zoo.data.batch import collate_batches
    from epfv2_zoo.data.synthetic import SyntheticEgoDataset
    from epfv2_zoo.evaluation.synthetic import synthetic_config_of_recipe
    from epfv2_zoo.models.registry import create_model
    from epfv2_zoo.recipes import load_recipe
    from epfv2_zoo.train.heatmap import HeatmapPretrain

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="synthetic_mnv4s",
                        help="a stage-2 synthetic recipe (default synthetic_mnv4s)")
    parser.add_argument("--heatmap", default=None, help="tokens from this stage-1 checkpoint's heatmaps, not labels")
    parser.add_argument("--refine-head", choices=("kpt", "param"), default=None,
                        help="the refinement head (default: the recipe's)")
    parser.add_argument("--steps", type=int, default=3000, help="optimiser steps (default 3000)")
    parser.add_argument("--batch-size", type=int, default=4, help="clips a step (default 4)")
    parser.add_argument("--lr", type=float, default=1e-3, help="AdamW learning rate (default 1e-3)")
    parser.add_argument("--eval-every", type=int, default=250, help="steps between test scores (default 250)")
    parser.add_argument("--clips", type=int, default=16, help="test clips scored (default 16)")
    parser.add_argument("--joints", default="wrist", help="name part of the joints to single out (default wrist)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if min(args.steps, args.batch_size, args.eval_every, args.clips) < 1:
        raise SystemExit("--steps, --batch-size, --eval-every and --clips must be >= 1")
    torch.manual_seed(args.seed)
    init = load_recipe(args.recipe)["model"]["init_args"]
    overrides = dict(init.get("overrides") or {})
    if args.refine_head is not None:
        overrides["heads__refine"] = args.refine_head
    model = create_model(init["arch"], **overrides)
    data_cfg, _ = synthetic_config_of_recipe(args.recipe)
    names = model.skeleton.joint_names
    chosen = [i for i, name in enumerate(names) if args.joints in name]
    if not chosen:
        raise SystemExit(f"no joint name contains {args.joints!r}; names: {names}")
    image_h, image_w = model.cfg.image_size
    reduction = model.backbone.reduction
    grid = (image_h // reduction, image_w // reduction)
    pos = model.position_encoding(*grid, device="cpu", dtype=torch.float32)
    heatmap = None
    if args.heatmap is not None:
        heatmap = HeatmapPretrain.load_from_checkpoint(args.heatmap, map_location="cpu").eval().requires_grad_(False)
        if heatmap.image_size != tuple(model.cfg.image_size):
            raise SystemExit(f"{args.heatmap} was trained at {heatmap.image_size}, the recipe's model takes "
                             f"{tuple(model.cfg.image_size)}")
    embed = nn.Sequential(nn.Linear(len(names), model.cfg.decoder.dim), nn.LayerNorm(model.cfg.decoder.dim))
    current = {}

    def tokens(images):
        batch = current["batch"]
        if heatmap is None:
            maps = oracle_tokens(batch.joints_2d.float(), batch.visibility, grid, float(reduction))
        else:
            with torch.no_grad():
                pred = heatmap(images).float()  # (B, T, V, J, h', w')
                pooled = F.adaptive_max_pool2d(pred.flatten(0, 2), grid)  # (N, J, h, w)
                maps = pooled.flatten(2).transpose(1, 2).reshape(*images.shape[:3], -1, len(names))
        return embed(maps), pos

    model.encode = tokens  # the instance's encoder: labels or stage-1 heatmaps in, tokens out
    params = [p for n, p in model.named_parameters() if not n.startswith(("backbone.", "projection."))]
    optimizer = torch.optim.AdamW(params + list(embed.parameters()), lr=args.lr, weight_decay=0.01)
    train, test = SyntheticEgoDataset(data_cfg, "train"), SyntheticEgoDataset(data_cfg, "test")
    picks = torch.linspace(0, len(test) - 1, min(args.clips, len(test))).long().tolist()
    test_batches = [collate_batches([test[i] for i in picks[k:k + 4]]) for k in range(0, len(picks), 4)]

    def score() -> tuple[float, float]:
        model.eval()
        errors = []
        with torch.no_grad():
            for batch in test_batches:
                current["batch"] = batch
                errors.append((model(batch).joints_headset - batch.joints_headset).norm(dim=-1).flatten(0, 1))
        model.train()
        err = torch.cat(errors) * 100
        return float(err.mean()), float(err[:, chosen].mean())

    source = "oracle tokens" if heatmap is None else f"heatmaps of {args.heatmap}"
    print(f"{args.recipe}: {init['arch']} decoder on {source}, {grid[0]}x{grid[1]} tokens a view", flush=True)
    loader = DataLoader(train, batch_size=args.batch_size, shuffle=True, collate_fn=collate_batches)
    curve, step, start = [], 0, time.perf_counter()
    while step < args.steps:
        for batch in loader:
            current["batch"] = batch
            out = model(batch)
            loss = sum((pred - batch.joints_headset).abs().sum(-1).mean()
                       for pred in (out.proposal, out.joints_headset))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            step += 1
            if step % args.eval_every == 0 or step == args.steps:
                every, singled = score()
                curve.append({"step": step, "mpjpe": every, args.joints: singled})
                print(f"step {step}: test MPJPE {every:.2f} cm, {args.joints} {singled:.2f} "
                      f"({time.perf_counter() - start:.0f} s)", flush=True)
            if step >= args.steps:
                break
    return curve


if __name__ == "__main__":
    main()
