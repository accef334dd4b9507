# Trainer defaults of the recipes that run on a CPU (the synthetic_* recipes): a recipe lists `base/trainer_cpu`
# under `base:` and states only what differs. Logs: TensorBoard under <default_root_dir>/lightning_logs
# (`tensorboard --logdir runs`); checkpoints: <default_root_dir>/checkpoints, so `--trainer.default_root_dir D`
# moves both and `--ckpt_path last` finds the last one.
seed_everything: 0                 # one seed for weights, data order and augmentation
trainer:
  accelerator: cpu                 # "gpu" and devices > 1 (strategy ddp) scale the same recipe out
  devices: 1
  precision: 32-true               # "bf16-mixed" for bf16 autocast
  gradient_clip_val: 1.0           # global gradient-norm clipping
  log_every_n_steps: 10
  check_val_every_n_epoch: null    # (so val_check_interval counts steps across epochs)
  deterministic: true
  logger: true                     # Lightning's default logger: TensorBoard (tensorboard is a dependency)
  callbacks:                       # the checkpoint last, so --trainer.callbacks.<key>=... addresses it
    - class_path: epfv2_zoo.train.callbacks.LearningRate
      init_args:
        logging_interval: step     # the warm-up + decay schedule, every logged step
    - class_path: epfv2_zoo.train.callbacks.Throughput   # train/device/samples_per_sec (clips), .../items_per_sec (views)
      init_args:
        window_size: 10               # batches the rates average over
    - class_path: epfv2_zoo.train.callbacks.ValidationFigure   # TensorBoard image val/figure: one validation clip
    - class_path: epfv2_zoo.train.callbacks.BestCheckpoint     # checkpoints/best.ckpt: lowest val/mpjpe (pose modules)
    - class_path: epfv2_zoo.train.callbacks.RunCheckpoint
      init_args:
        save_last: true            # <default_root_dir>/checkpoints/last.ckpt, for `--ckpt_path last`
        every_n_train_steps: 100   # a killed run loses at most 100 steps
