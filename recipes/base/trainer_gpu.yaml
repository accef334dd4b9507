# Trainer defaults of the paper-setting recipes (EgoBody3M / Ego4View on GPUs, Sec. 4.1): 40k steps, bf16 autocast,
# validation every 5000 steps. Logs: TensorBoard under <default_root_dir>/lightning_logs; checkpoints:
# <default_root_dir>/checkpoints. Several GPUs or nodes: --trainer.devices N --trainer.strategy ddp (docs/results).
seed_everything: 0                 # one seed for weights, data order and augmentation
trainer:
  max_steps: 40000                 # the paper: 40k optimisation steps
  accelerator: auto
  devices: 1
  precision: bf16-mixed            # bf16 autocast; 32-true for fp32
  gradient_clip_val: 1.0           # global gradient-norm clipping
  val_check_interval: 5000         # validate every N steps
  check_val_every_n_epoch: null    # (so val_check_interval counts steps across epochs)
  log_every_n_steps: 50
  logger: true                     # Lightning's default logger: TensorBoard (tensorboard is a dependency)
  callbacks:                       # the checkpoint last, so --trainer.callbacks.<key>=... addresses it
    - class_path: epfv2_zoo.train.callbacks.LearningRate
      init_args:
        logging_interval: step     # the warm-up + decay schedule, every logged step
    - class_path: epfv2_zoo.train.callbacks.Throughput   # train/device/samples_per_sec (clips), .../items_per_sec (views)
      init_args:
        window_size: 50               # batches the rates average over
    - class_path: epfv2_zoo.train.callbacks.ValidationFigure   # TensorBoard image val/figure: one validation clip
    - class_path: epfv2_zoo.train.callbacks.BestCheckpoint     # checkpoints/best.ckpt: lowest val/mpjpe (pose modules)
    - class_path: epfv2_zoo.train.callbacks.RunCheckpoint
      init_args:
        save_last: true            # <default_root_dir>/checkpoints/last.ckpt, for `--ckpt_path last`
        every_n_train_steps: 2000
