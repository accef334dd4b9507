# Facts of the weight 'epfv1-small.synth': its registry record (epfv2_zoo/hub/records.py reads it) and its model card's
# text (model_cards/template.md). Schema: the docstring of epfv2_zoo/hub/records.py.
name: epfv1-small.synth
architecture: epfv1-small
# The repo folder ships inside the package (epfv2_zoo/weights/epfv1-small.synth/): `epfv2_zoo.load` reads it
# offline through the Hugging Face cache, with the sha256 of every file checked against the lines below.
status: bundled
repo_id: epfv2-zoo/epfv1-small.synth
revision: 21a04374860d10b07f6c09f36b78f2e5c154f295
files:
  config.json: ffe890fa7741e75679f98822c979671c753dee6ff4d2de2d0ae759a3656c95d9
  model.safetensors: 1fd1367793aa585ced17838bbe5d41199a1182b6bf193f4f4bf7d0422ff22d89
  rig.json: 346345a664d97a86cb5d8bb2d903fdc2a319e982df7b880d2b4949e10e519e26
rig: synthetic_egobody3m
training_data: 'The built-in synthetic egocentric rig (epfv2_zoo.data.synthetic: procedurally animated capsule bodies
  rendered through the simulated EgoBody3M-like 4-camera monochrome Double Sphere headset, 64x96 px per view) - not
  real data. Two stages, as epfv2-small.synth: the test_resnet image encoder was first trained from random
  initialisation on 2D joint heatmaps of the synthetic views (recipe synthetic_heatmap, 2000 steps), then its
  weights frozen (its BatchNorm statistics following the new data)
  while EgoPoseFormer v1 (per-joint queries, the MLP proposal and three deformable stereo-attention PRFormer
  layers) trained on 96 synthetic sequences (recipe synthetic_epfv1_small, 1500 steps, 1 CPU core).'
datasets: []
teacher: null
license: apache-2.0
license_name: null
license_link: null
summary: 'EgoPoseFormer v1 at epfv2-small''s size (test_resnet, 4 views at 64x96, C = 32): the Table 1 baseline that
  trains on 2 CPU cores beside epfv2-small.synth, under the same encoder, objective and data.'
intended_use: 'Comparing egocentric 3D body tracking architectures (the EPFv2 paper''s Table 1) on the same
  data, rig, objective and metrics as EPFv2.'
limitations: 'A baseline for comparison, not a model to deploy. Trained on the synthetic rig only, it has never seen a
  real person or a real headset image. Trained for one camera rig: another headset needs its own rig file and
  fine-tuning. Its accuracy is that of a 10-minute CPU run (both stages), far from the paper''s EgoBody3M numbers. Not for
  safety-critical use.'
metrics:                         # measured by metrics_command; equal to config.json's (a test checks it)
  mpjpe: 12.19943008309615
  mpjve: 1.7870146505380098
  pa_mpjpe: 7.477454093680534
  mpjpe_wrists: 19.28629416477804
  mpjpe_shoulders: 3.6275647060571488
  mpjpe_legs: 11.21598344610919
  mpjpe_feet: 21.771145342984298
metrics_dataset: "the synthetic rig's test split (8 held-out subjects and motions, streamed frame by frame, 8 sequences of 32 frames at 64x96, data seed 0, recipe synthetic_epfv1_small), headset frame"
metrics_command: "epfv2 evaluate epfv1-small.synth"
reproduce:
  - epfv2 fit --config synthetic_heatmap      # stage 1: heatmap pre-training of the encoder
  - epfv2 fit --config synthetic_epfv1_small  # stage 2: EPFv1 on the frozen encoder
  - epfv2 evaluate runs/synthetic_epfv1_small/checkpoints/last.ckpt --out runs/synthetic_epfv1_small/metrics.json
  - epfv2 publish runs/synthetic_epfv1_small/checkpoints/last.ckpt --name epfv1-small.synth --repo-id epfv2-zoo/epfv1-small.synth --metrics-file runs/synthetic_epfv1_small/metrics.json --out epfv2_zoo/weights/epfv1-small.synth --bundle
  - epfv2 evaluate epfv1-small.synth          # the bundled weights, the same numbers
