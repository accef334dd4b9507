"""Does a model learn on the synthetic rig within a CPU budget? Validation MPJPE every K steps beside the mean pose.

Trains one registered architecture on the synthetic rig (64x96 views, 8-frame clips, 32-frame sequences, batch 2,
AdamW with a 10-step warm-up then cosine) and prints, every ``--every`` steps, the validation MPJPE / MPJVE and
per-part errors (cm, headset frame), after first printing the MPJPE of the mean-training-pose predictor on the same
validation clips: a model whose numbers sit at that baseline has not yet learnt anything from the images.

Run: ``.venv/bin/python benchmarks/learning_curve.py epfv2-r18 --steps 400 --train-sequences 48``
     ``.venv/bin/python benchmarks/learning_curve.py epfv2-tiny --steps 1500 --lr 2e-3 --every 250 --set num_views=4``
"""

from __future__ import annotations

import argparse
import json
import time


def _parse_set(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        out[key] = json.loads(value)
    return out


def main(argv: list[str] | None = None) -> None:
    import lightning as L
    import torch

    from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
    from epfv2_zoo.train.config import OptimConfig
    from epfv2_zoo.train.data import SyntheticDataModule
    from epfv2_zoo.train.supervised import EPFv2Supervised

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("arch")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--every", type=int, default=50, help="validate every N steps")
    parser.add_argument("--train-sequences", type=int, default=4)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=JSON", help="model overrides (a__b=value)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    h, w, clip = 64, 96, 8
    data = SyntheticConfig(image_size=(h, w), clip_len=clip, stride=clip, sequence_length=32,
                           train_sequences=args.train_sequences, val_sequences=2, test_sequences=2,
                           unlabeled_sequences=0, seed=0)

    from epfv2_zoo.body import EGOBODY3M_SKELETON
    from epfv2_zoo.evaluation.baselines import mean_pose_metrics

    baseline = mean_pose_metrics(SyntheticEgoDataset(data, "train"), SyntheticEgoDataset(data, "val"),
                                 EGOBODY3M_SKELETON, units="cm")
    print(f"mean-pose baseline: validation MPJPE {baseline['mpjpe']:.2f} cm", flush=True)
    L.seed_everything(0, verbose=False)
    overrides = {"image_size": [h, w], "decoder__window": clip,
                 **_parse_set(args.set)}
    module = EPFv2Supervised(arch=args.arch, overrides=overrides, metric_units="cm",
                             optim=OptimConfig(lr=args.lr, warmup_steps=10))
    start = time.perf_counter()

    class Report(L.Callback):
        def on_validation_end(self, trainer, pl_module):
            m = trainer.callback_metrics
            cells = " ".join(f"{k.removeprefix('val/')} {float(v):.2f}" for k, v in m.items()
                             if k.startswith("val/mpjpe") or k == "val/mpjve")
            print(f"step {trainer.global_step:5d}: {cells}  ({time.perf_counter() - start:.0f} s)", flush=True)

    trainer = L.Trainer(max_steps=args.steps, max_epochs=-1, val_check_interval=args.every,
                        check_val_every_n_epoch=None, gradient_clip_val=1.0, callbacks=[Report()], accelerator="cpu",
                        devices=1, logger=False, enable_checkpointing=False, enable_progress_bar=True,
                        enable_model_summary=False, num_sanity_val_steps=0)
    trainer.fit(module, datamodule=SyntheticDataModule(config=data, batch_size=2))


if __name__ == "__main__":
    main()
