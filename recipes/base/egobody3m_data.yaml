# EgoBody3M with the paper's input (Sec. 4.1): 16-frame clips, the official split lists; every camera is resized to
# the model's input size (the presets': 256x320; `epfv2 fit` gives the data the model's), calibration updated.
#   epfv2 calibrate egobody3m data/egobody3m/<seq> ... --out data/egobody3m_rig.json   # once: fit the rig
data:
  class_path: epfv2_zoo.train.data.EgoBody3MDataModule
  init_args:
    batch_size: 16                 # clips per step (the paper)
    eval_batch_size: 16
    num_workers: 8
    train:
      root: data/egobody3m         # unzipped <seq>/frameNNNN_cam{k}.jpg + frameNNNN.json
      rig_file: data/egobody3m_rig.json   # from `epfv2 calibrate egobody3m`
      split: train                 # official lists (egobody3m_splits.json)
      splits_file: data/egobody3m_splits.json
      clip_len: 16                 # frames per clip = the temporal window
      stride: 8
      annotation_levels_allowed: [0]   # frames with another annotation_level are masked out
      resize_mode: resize
    val:
      root: data/egobody3m
      rig_file: data/egobody3m_rig.json
      split: validation
      splits_file: data/egobody3m_splits.json
      clip_len: 16
      stride: 16
    test:
      root: data/egobody3m
      rig_file: data/egobody3m_rig.json
      split: test
      splits_file: data/egobody3m_splits.json
      clip_len: 16
      stride: 16
