"""Per-joint 2D error of a heatmap pre-training checkpoint (stage 1) on synthetic test frames: which joints its
encoder localises.

Run: ``.venv/bin/python benchmarks/heatmap_joint_errors.py CKPT [--limb-layers] [--sequences 4] [--far 16]``. Prints,
per joint, the median and the mean distance (input-image pixels) between the heatmap argmax and the label over the
views where the joint is visible, the share of those views where it is more than ``--far`` px off (a median hides a
joint that is found in most views and mistaken for another in the rest), and how often it is visible; the test split
is rendered at the checkpoint's input size.
"""

from __future__ import annotations

import argparse


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    import torch

    from epfv2_zoo.body import get_skeleton
    from epfv2_zoo.data.batch import collate_batches
    from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
    from epfv2_zoo.models.registry import get_config
    from epfv2_zoo.train.heatmap import HeatmapPretrain, heatmap_argmax

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="a HeatmapPretrain checkpoint (.ckpt)")
    parser.add_argument("--limb-layers", action="store_true", help="test motion with limb layers")
    parser.add_argument("--sequences", type=int, default=4, help="test sequences (32 frames, every 4th scored)")
    parser.add_argument("--far", type=float, default=16.0, help="px beyond which a view's estimate counts as far off")
    args = parser.parse_args(argv)
    module = HeatmapPretrain.load_from_checkpoint(args.checkpoint, map_location="cpu").eval()
    cfg = SyntheticConfig(image_size=module.image_size, clip_len=1, stride=4, sequence_length=32, train_sequences=0,
                          test_sequences=args.sequences, limb_layers=args.limb_layers)
    test = SyntheticEgoDataset(cfg, "test")
    errors, visible = [], []
    with torch.no_grad():
        for start in range(0, len(test), 8):
            batch = collate_batches([test[i] for i in range(start, min(start + 8, len(test)))])
            uv, vis = module.labels(batch)
            found = module.pixel_map.inverse_apply(heatmap_argmax(module(batch.images).float()))
            errors.append((found - uv.float()).norm(dim=-1).flatten(0, 2))
            visible.append(vis.flatten(0, 2))
    err, vis = torch.cat(errors), torch.cat(visible)
    skeleton = get_skeleton(get_config(module.arch).skeleton)
    names = [skeleton.joint_names[j] for j in (module.joints or range(skeleton.num_joints))]
    out = {}
    print(f"{args.checkpoint}: {len(test)} frames x 4 views at {module.image_size[0]}x{module.image_size[1]}")
    for j, name in enumerate(names):
        seen = err[:, j][vis[:, j]]
        stats = ({"median": float(seen.median()), "mean": float(seen.mean()),
                  "far": float((seen > args.far).float().mean())} if len(seen)
                 else dict.fromkeys(("median", "mean", "far"), float("nan")))
        row = out[name] = {**stats, "visible": float(vis[:, j].float().mean())}
        print(f"  {name:22s} median {row['median']:6.1f} px, mean {row['mean']:6.1f}, over {args.far:g} px in "
              f"{row['far']:.2f}   visible in {row['visible']:.2f} of the views")
    print(f"  all visible joints: mean {float(err[vis].mean()):.2f} px")
    return out


if __name__ == "__main__":
    main()
