# The built-in synthetic egocentric rig at CPU size: 96x128 views, 8-frame clips, 16 training sequences.
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    config:
      image_size: [96, 128]        # (H, W) of every rendered view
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
