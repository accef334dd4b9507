# Facts of the weight 'epfv2-r18.synth': its registry record (epfv2_zoo/hub/records.py reads it) and its model card's
# text (model_cards/template.md). Schema: the docstring of epfv2_zoo/hub/records.py.
name: epfv2-r18.synth
architecture: epfv2-r18
# The repo folder ships inside the package (epfv2_zoo/weights/epfv2-r18.synth/): `epfv2_zoo.load` reads it offline
# through the Hugging Face cache, with the sha256 of every file checked against the lines below.
status: bundled
repo_id: epfv2-zoo/epfv2-r18.synth
revision: 289ed0deb569b5bc8e3fb6e99609658c6c97e6dd
files:
  config.json: 0349b25ebc11f51aa7fb083bf6481697a173ab7f0b9ccb113ff64c6d86aebb80
  model.safetensors: 6c66444e9aadfaea26fbfe22c3998988528a74dc4f20e6897be3adee232fa74f
  rig.json: b2ad94fc073dc9aad768d3b6e0bd52f3a83c633869268f0b4baf56b129e583e0
rig: synthetic_egobody3m
training_data: 'The built-in synthetic egocentric rig (epfv2_zoo.data.synthetic: procedurally animated capsule bodies
  rendered through the simulated EgoBody3M-like 4-camera monochrome Double Sphere headset, 128x160 px per view) - not
  real data. The motion is the wide procedural repertoire without crawling and jumping (held out: the held_out split),
  with limb layers: arm and leg motion drawn on its own clock, which the headset trajectory does not announce
  (epfv2_zoo/data/synthetic/motion_layers.py). Two stages, as in the paper and as epfv2-mnv4s.synth, on 2 CPU cores:
  the ResNet-18 image encoder (up to its stride-16 layer3) was first trained from random initialisation on 2D joint
  heatmaps of the synthetic views of 1024 sequences of the classic activities with limb layers (recipe
  synthetic_heatmap_r18, 4000 steps, 70 minutes), then its weights frozen (its BatchNorm statistics following the new
  data) while the EPFv2 decoder and heads trained on 192 synthetic sequences (recipe synthetic_r18_wide, 9000 steps,
  100 minutes).'
datasets: []
teacher: null
license: apache-2.0
license_name: null
license_link: null
summary: EgoPoseFormer v2 with a ResNet-18 image encoder, the paper's default benchmarking model, at a CPU-trainable
  size - 4 monochrome headset views of 128x160 (the paper's 256x320 halved) read at ResNet-18's stride-16 level
  (layer3; the 8x10 tokens a view of the paper's stride 32 at 256x320), C = 128, one proposal and one refinement
  layer, causal temporal attention over 8 frames, the kpt refinement head (offsets on the proposal, the paper's
  ablation 1, so no joint rotations or body scales) with per-joint uncertainty and the headset query; EgoBody3M's
  26-joint body. Stored as float16 (loaded as float32).
intended_use: 'Research and prototyping of egocentric 3D body tracking from headset cameras: batch inference on
  clips or frame-by-frame streaming (`model.stream(rig)`), ONNX export, and a starting point for fine-tuning on a new
  headset (`finetune_new_headset` starts from it).'
limitations: 'Trained on the synthetic rig only: it has never seen a real person or a real headset image and will not
  work on real recordings until fine-tuned on real data. Trained for one camera rig (synthetic_egobody3m at 128x160);
  another headset needs its own rig file and fine-tuning. Its accuracy is that of a few CPU hours of training, far
  from the paper''s EgoBody3M numbers. On motion kinds it never saw (crawling and jumping: `epfv2 evaluate --model
  epfv2-r18.synth --split held_out`) its MPJPE is 10.26 cm, 1.35x its test split''s. The wrists are its weakest
  part (table above). Its per-joint uncertainty is overconfident (coverage_1sigma above against the 0.20 a calibrated
  model has). Not for safety-critical use.'
metrics:                         # measured by metrics_command; equal to config.json's (a test checks it)
  mpjpe: 7.608472111344344
  mpjve: 1.6598253911577168
  pa_mpjpe: 7.0080495775916924
  mpjpe_wrists: 21.532844540309796
  mpjpe_shoulders: 1.4479822193710346
  mpjpe_legs: 5.151725606499502
  mpjpe_feet: 12.481686374466657
  nll: -6.624727913669165
  coverage_1sigma: 0.07091346153846154
  coverage_2sigma: 0.2926682692307692
metrics_dataset: "the synthetic rig's test split (8 held-out subjects and motions, wide motion without crawl, jump, limb layers, streamed frame by frame, 8 sequences of 32 frames at 128x160, data seed 0, recipe synthetic_r18_wide), headset frame"
metrics_command: "epfv2 evaluate --model epfv2-r18.synth"
reproduce:
  - epfv2 fit --config synthetic_heatmap_r18        # stage 1: heatmap pre-training of the encoder (1024 sequences)
  - epfv2 fit --config synthetic_r18_wide           # stage 2: the decoder and heads, the encoder's weights frozen
  - epfv2 evaluate --model runs/synthetic_r18_wide/checkpoints/last.ckpt
  - epfv2 publish runs/synthetic_r18_wide/checkpoints/last.ckpt --name epfv2-r18.synth --repo-id epfv2-zoo/epfv2-r18.synth --dtype float16 --out published/epfv2-r18.synth
  - epfv2 evaluate --model published/epfv2-r18.synth --out metrics.json   # the stored (float16) weights
  - epfv2 publish published/epfv2-r18.synth --name epfv2-r18.synth --repo-id epfv2-zoo/epfv2-r18.synth --metrics-file metrics.json --out epfv2_zoo/weights/epfv2-r18.synth --bundle
  - epfv2 evaluate --model epfv2-r18.synth          # the bundled weights, the same numbers
  - epfv2 evaluate --model epfv2-r18.synth --split held_out   # crawling and jumping, never seen in training
overrides:                         # the CPU-size model against the registered (paper-size) epfv2-r18
  image_size: [128, 160]           # the paper's 256x320 halved
  backbone__feature_level: -2      # stride 16 (layer3): the same 8x10 tokens a view as the paper's stride 32 at 256x320
  decoder__window: 8               # temporal window = the 8-frame training clips (the paper: 16)
  heads__refine: kpt               # offsets on the proposal (the paper's ablation 1; docs/results/weights.md)
