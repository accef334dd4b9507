# Offline auto-labeling, stage 1 (paper Sec. 3.3): a trained teacher labels the synthetic "unlabeled" split once and
# writes its clips with their labels as resumable litdata shards (epfv2_zoo.train.pseudo_label_writer). Stage 2:
# recipes/synthetic_als_offline_r18.yaml.
# epfv2 predict --config recipes/synthetic_pseudo_label.yaml --model.init_args.init_from <teacher name or folder>
# Re-running the same command resumes: batches of complete parts are skipped without a teacher forward.
seed_everything: 0                 # fixed seed (prediction itself is deterministic)
trainer:
  accelerator: auto                # the teacher's forward only; any accelerator
  devices: 1                       # more devices (DDP): each rank writes its own parts, merged at the end
  precision: 32-true               # pseudo-labels are stored as float32 whatever the compute precision
  logger: false                    # nothing to log while predicting
  default_root_dir: runs/pseudo_labels   # beside the shards it writes
  callbacks:
    - class_path: epfv2_zoo.train.pseudo_label_writer.PseudoLabelWriter
      init_args:
        output_dir: runs/pseudo_labels  # litdata shards + manifest.json; what the student recipe reads
        batches_per_part: 16       # predict batches per resumable part (what a dying rank redoes at most)
        image_format: jpeg         # the clips' images are stored with their labels: jpeg is about 10x smaller
model:
  class_path: epfv2_zoo.train.pseudo_label_writer.PseudoLabeler
  init_args:
    arch: epfv2-r50                # the teacher's registered architecture (must match its published config.json)
    overrides:                     # config switches, "section__field": value (as the teacher was trained)
      image_size: [128, 160]       # the input size, stated once: the data's (and the student's)
    init_from: null                # REQUIRED on the command line: zoo name, hf-hub:org/repo@rev or published folder
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    predict_split: unlabeled       # the split the teacher labels (its items carry no labels)
    config:                        # must equal the student recipe's data.config (same clips, same sequence ids)
      clip_len: 16                 # frames per clip: the r18/r50 temporal window
      stride: 16                   # clip starts every 16 frames: each frame labeled once, no overlap
      sequence_length: 160         # frames per synthetic sequence ((160 - 16) % 16 == 0: every frame is covered)
      train_sequences: 8           # (unused here; kept equal to the student recipe)
      unlabeled_sequences: 32      # the unlabeled pool: 32 x 160 = 5120 frames
      rig: default                 # the EgoBody3M-like 4-camera rig
      seed: 0                      # master seed of the synthetic data
    eval_batch_size: 8             # clips per predict batch
    num_workers: 2                 # rendering workers
