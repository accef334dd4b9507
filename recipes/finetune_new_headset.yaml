# Fine-tune a published EPFv2 on your own headset: your camera rig (any count of cameras, any of the supported camera
# models), your calibration, your recordings in the EgoBody3M layout (<seq>/frameNNNN_cam{k}.jpg + frameNNNN.json).
# Write the rig by hand (epfv2_zoo/geometry/example_rig.yaml) or fit it (`epfv2 calibrate`), then:
#   epfv2 fit --config finetune_new_headset --model.init_args.overrides '{"num_views": 3}'
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_gpu
trainer:
  max_steps: 5000                  # fine-tuning budget
  val_check_interval: 1000
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    arch: epfv2-r18                # must be the architecture of init_from
    init_from: epfv2-r18           # published weights to start from
    freeze_backbone: false         # true: train only the decoder and heads (little data)
    overrides:
      num_views: 4                 # your headset's camera count (embeddings and view fusion are adapted)
    schedule:                      # the starting model finished Eq. 12's schedules (w_d = 0, uncertainty attached):
      w_d_start: 0.0               # continue there; restarting them (w_d 1 -> 0, detached -> attached) scored worse
      w_d_end: 0.0                 # on headset-B's validation split (README, "Fine-tune on your own headset")
      detach_start: 0.0
      detach_end: 0.0
    optim:
      lr: 0.0003
      weight_decay: 0.0005
      warmup_steps: 200
      decay: cosine
data:
  class_path: epfv2_zoo.train.data.EgoBody3MDataModule
  init_args:
    batch_size: 16
    num_workers: 8
    train:
      root: data/my_headset
      rig_file: data/my_headset_rig.yaml
      sequences: null              # null: every sequence folder under root (or list them)
      clip_len: 16
    val:
      root: data/my_headset_val
      rig_file: data/my_headset_rig.yaml
      clip_len: 16
      stride: 16
