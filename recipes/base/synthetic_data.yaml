# The built-in synthetic egocentric rig at CPU size: 8-frame clips, 16 training sequences; every view is rendered at
# the model's input size (model.init_args.overrides.image_size or the architecture's; `epfv2 fit` links it).
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    config:
      clip_len: 8                  # frames per training clip
      stride: 4                    # frames between clip starts
      sequence_length: 96          # frames per synthetic sequence (30 fps)
      train_sequences: 16          # distinct subjects x motions
      val_sequences: 2
      test_sequences: 4
      rig: default                 # the EgoBody3M-like 4-camera monochrome Double Sphere rig
      domain: default
      seed: 0
    batch_size: 4                  # clips per step
    eval_batch_size: 8
