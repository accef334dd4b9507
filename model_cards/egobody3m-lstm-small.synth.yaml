# Facts of the weight 'egobody3m-lstm-small.synth': its registry record (epfv2_zoo/hub/records.py reads it) and its model card's
# text (model_cards/template.md). Schema: the docstring of epfv2_zoo/hub/records.py.
name: egobody3m-lstm-small.synth
architecture: egobody3m-lstm-small
# The repo folder ships inside the package (epfv2_zoo/weights/egobody3m-lstm-small.synth/): `epfv2_zoo.load` reads it
# offline through the Hugging Face cache, with the sha256 of every file checked against the lines below.
status: bundled
repo_id: epfv2-zoo/egobody3m-lstm-small.synth
revision: 68b8dd8eff43be1f91f5fc66d232a4e257e45dc9
files:
  config.json: 3ba67f407ec0432001478ca22f2e0229b1374e09fcfafa72c1223f3890649d86
  model.safetensors: 3c93aa5af4cb2bd4c63e9aa28867515b9290f9d0dcc6b60d2e7b9eb82f62c1ca
  rig.json: 346345a664d97a86cb5d8bb2d903fdc2a319e982df7b880d2b4949e10e519e26
rig: synthetic_egobody3m
training_data: 'The built-in synthetic egocentric rig (epfv2_zoo.data.synthetic: procedurally animated capsule bodies
  rendered through the simulated EgoBody3M-like 4-camera monochrome Double Sphere headset, 64x96 px per view) - not
  real data. Two stages, as epfv2-small.synth: the test_resnet image encoder was first trained from random
  initialisation on 2D joint heatmaps of the synthetic views (recipe synthetic_heatmap, 2000 steps), then its
  weights frozen (its BatchNorm statistics following the new data)
  while the LSTM model (per-view latents and the headset-pose token into a 2-layer LSTM, keypoint output)
  trained on 96 synthetic sequences (recipe synthetic_lstm_small, 1500 steps, 1 CPU core).'
datasets: []
teacher: null
license: apache-2.0
license_name: null
license_link: null
summary: 'EgoBody3M''s LSTM model at epfv2-small''s size (test_resnet, 4 views at 64x96): the Table 1 baseline that
  trains on 2 CPU cores beside epfv2-small.synth, under the same encoder, objective and data.'
intended_use: 'Comparing egocentric 3D body tracking architectures (the EPFv2 paper''s Table 1) on the same
  data, rig, objective and metrics as EPFv2.'
limitations: 'A baseline for comparison, not a model to deploy. Trained on the synthetic rig only, it has never seen a
  real person or a real headset image. Trained for one camera rig: another headset needs its own rig file and
  fine-tuning. Its accuracy is that of a 9-minute CPU run (both stages), far from the paper''s EgoBody3M numbers. Not for
  safety-critical use.'
metrics:                         # measured by metrics_command; equal to config.json's (a test checks it)
  mpjpe: 11.688651252188016
  mpjve: 1.4905424064652277
  pa_mpjpe: 6.918889628065683
  mpjpe_wrists: 19.517846044978903
  mpjpe_shoulders: 3.538290826533442
  mpjpe_legs: 9.800816765794549
  mpjpe_feet: 21.355049704022854
metrics_dataset: "the synthetic rig's test split (8 held-out subjects and motions, streamed frame by frame, 8 sequences of 32 frames at 64x96, data seed 0, recipe synthetic_lstm_small), headset frame"
metrics_command: "epfv2 evaluate egobody3m-lstm-small.synth"
reproduce:
  - epfv2 fit --config synthetic_heatmap     # stage 1: heatmap pre-training of the encoder
  - epfv2 fit --config synthetic_lstm_small  # stage 2: the LSTM model on the frozen encoder
  - epfv2 evaluate runs/synthetic_lstm_small/checkpoints/last.ckpt --out runs/synthetic_lstm_small/metrics.json
  - epfv2 publish runs/synthetic_lstm_small/checkpoints/last.ckpt --name egobody3m-lstm-small.synth --repo-id epfv2-zoo/egobody3m-lstm-small.synth --metrics-file runs/synthetic_lstm_small/metrics.json --out epfv2_zoo/weights/egobody3m-lstm-small.synth --bundle
  - epfv2 evaluate egobody3m-lstm-small.synth          # the bundled weights, the same numbers
