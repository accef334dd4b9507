# Facts of the weight 'epfv2-mnv4s.synth': its registry record (epfv2_zoo/hub/records.py reads it) and its model card's
# text (model_cards/template.md). Schema: the docstring of epfv2_zoo/hub/records.py.
name: epfv2-mnv4s.synth
architecture: epfv2-mnv4s
# The repo folder ships inside the package (epfv2_zoo/weights/epfv2-mnv4s.synth/): `epfv2_zoo.load` reads it offline
# through the Hugging Face cache, with the sha256 of every file checked against the lines below.
status: bundled
repo_id: epfv2-zoo/epfv2-mnv4s.synth
revision: f18fbc84e1cb8cf50aa9b7b897b3ae1458501b91
files:
  config.json: 966f313fc0b85c6cf63fc103ebad02587a3023b2341a0c49f1441eb3457e224b
  model.safetensors: b704248cbd073399ad491a0d0c822f44868a1454b17b429651339f2b2e500858
  rig.json: b2ad94fc073dc9aad768d3b6e0bd52f3a83c633869268f0b4baf56b129e583e0
rig: synthetic_egobody3m
training_data: 'The built-in synthetic egocentric rig (epfv2_zoo.data.synthetic: procedurally animated capsule bodies
  rendered through the simulated EgoBody3M-like 4-camera monochrome Double Sphere headset, 128x160 px per view) - not
  real data. The motion is the wide procedural repertoire without crawling and jumping (held out: the held_out split),
  with limb layers: arm and leg motion drawn on its own clock, which the headset trajectory does not announce
  (epfv2_zoo/data/synthetic/motion_layers.py). Two stages, as in the paper, each on one of 2 CPU cores: the
  MobileNetV4-S image encoder was first trained from random initialisation on 2D joint heatmaps of the synthetic views
  of 1024 sequences of the classic activities with limb layers (recipe synthetic_heatmap_mnv4s, 4000 steps, 63
  minutes), then its weights frozen (its BatchNorm statistics following the new data) while the EPFv2 decoder and
  heads trained on 192 synthetic sequences (recipe
  synthetic_mnv4s_wide, 9000 steps, 37 minutes, resumed once from its step-7600 checkpoint).'
datasets: []
teacher: null
license: apache-2.0
license_name: null
license_link: null
summary: EgoPoseFormer v2 with a MobileNetV4-Conv-Small image encoder, the paper's lightweight deployment model, at a
  CPU-trainable size - 4 monochrome headset views of 128x160 (the paper's 256x320 halved), C = 128, one proposal and
  one refinement layer, causal temporal attention over 8 frames, the kpt refinement head (offsets on the proposal,
  the paper's ablation 1, so no joint rotations or body scales) with per-joint uncertainty and the headset query;
  EgoBody3M's 26-joint body.
intended_use: 'A paper-architecture model to try, stream, export and fine-tune without a GPU: `epfv2 demo --model
  epfv2-mnv4s`, `epfv2 track` on a recording of the synthetic rig, ONNX export and the torch-free runtime; a
  starting point for fine-tuning (at 128x160, or at another size with its position grid unchanged: a CNN).'
limitations: 'Trained on the synthetic rig only: it has never seen a real person or a real headset image and will not
  work on real recordings until fine-tuned on real data. Trained for one camera rig (synthetic_egobody3m at 128x160);
  another headset needs its own rig file and fine-tuning. Its accuracy is that of a few CPU hours of training, far
  from the paper''s EgoBody3M numbers. On motion kinds it never saw (crawling and jumping: `epfv2 evaluate --model
  epfv2-mnv4s.synth --split held_out`) its MPJPE is 11.31 cm, 1.47x its test split''s. The wrists are its weakest
  part (table above). Its per-joint uncertainty is overconfident (coverage_1sigma above against the 0.20 a calibrated
  model has). Not for safety-critical use.'
metrics:                         # measured by metrics_command; equal to config.json's (a test checks it)
  mpjpe: 7.671584543256997
  mpjve: 1.6073811623434
  pa_mpjpe: 7.2206972983144215
  mpjpe_wrists: 23.553236585097775
  mpjpe_shoulders: 1.520882130755827
  mpjpe_legs: 4.610213448775169
  mpjpe_feet: 11.92457306262374
  nll: -6.480136096092996
  coverage_1sigma: 0.08653846153846154
  coverage_2sigma: 0.31204927884615385
metrics_dataset: "the synthetic rig's test split (8 held-out subjects and motions, wide motion without crawl, jump, limb layers, streamed frame by frame, 8 sequences of 32 frames at 128x160, data seed 0, recipe synthetic_mnv4s_wide), headset frame"
metrics_command: "epfv2 evaluate --model epfv2-mnv4s.synth"
reproduce:
  - epfv2 fit --config synthetic_heatmap_mnv4s      # stage 1: heatmap pre-training of the encoder (1024 sequences)
  - epfv2 fit --config synthetic_mnv4s_wide         # stage 2: the decoder and heads, encoder frozen
  - epfv2 evaluate --model runs/synthetic_mnv4s_wide/checkpoints/last.ckpt --out runs/synthetic_mnv4s_wide/metrics.json
  - epfv2 publish runs/synthetic_mnv4s_wide/checkpoints/last.ckpt --name epfv2-mnv4s.synth --repo-id epfv2-zoo/epfv2-mnv4s.synth --metrics-file runs/synthetic_mnv4s_wide/metrics.json --out epfv2_zoo/weights/epfv2-mnv4s.synth --bundle
  - epfv2 evaluate --model epfv2-mnv4s.synth        # the bundled weights, the same numbers
  - epfv2 evaluate --model epfv2-mnv4s.synth --split held_out   # crawling and jumping, never seen in training
overrides:                         # the CPU-size model against the registered (paper-size) epfv2-mnv4s
  image_size: [128, 160]           # the paper's 256x320 halved
  backbone__feature_level: -2      # stride 16: the same 8x10 tokens a view as the paper's stride 32 at 256x320
  decoder__window: 8               # temporal window = the 8-frame training clips (the paper: 16)
  heads__refine: kpt               # offsets on the proposal (the paper's ablation 1; docs/results/weights.md)
