# Facts of the weight 'epfv2-small.synth': its registry record (epfv2_zoo/hub/records.py reads it) and its model
# card's text (model_cards/template.md). Schema: the docstring of epfv2_zoo/hub/records.py.
name: epfv2-small.synth
architecture: epfv2-small
# The repo folder ships inside the package (epfv2_zoo/weights/epfv2-small.synth/): `epfv2_zoo.load` reads it
# offline through the Hugging Face cache, with the sha256 of every file checked against the lines below.
status: bundled
repo_id: epfv2-zoo/epfv2-small.synth
revision: 5a338c2eba1880c77f814a82eb4e88745236b447
files:
  config.json: 9092a8cc449837e58a69024653f9554441b258830dfd079e8a408f93b883bd07
  model.safetensors: a4e9a3d19e3f4136bca9886b3d165abcc59dbe2b439489be1f45dd6b793dcded
  rig.json: 346345a664d97a86cb5d8bb2d903fdc2a319e982df7b880d2b4949e10e519e26
rig: synthetic_egobody3m
training_data: 'The built-in synthetic egocentric rig (epfv2_zoo.data.synthetic: procedurally animated capsule bodies
  rendered through the simulated EgoBody3M-like 4-camera monochrome Double Sphere headset, 64x96 px per view) - not
  real data. Two stages, as in the paper: the test_resnet image encoder was first trained from random initialisation
  on 2D joint heatmaps of the synthetic views (recipe synthetic_heatmap, 2000 steps), then its weights frozen (its
  BatchNorm statistics following the new data) while the EPFv2
  decoder and heads trained on 96 synthetic sequences (recipe synthetic_small, 1500 steps, 2 CPU cores).'
datasets: []
teacher: null
license: apache-2.0
license_name: null
license_link: null
summary: The zoo's working default, small enough to train on 2 CPU cores and to ship inside the package. EgoPoseFormer
  v2 (architecture epfv2-small) with timm's tiny test_resnet image encoder, a C = 32 decoder (one proposal and one
  refinement layer, causal temporal attention over 8 frames), the FK parameter head and per-joint uncertainty, fed 4
  monochrome headset views of 64x96 and the headset pose; EgoBody3M's 26-joint body.
intended_use: 'Trying the zoo end to end without a GPU or a download: `epfv2 demo`, `epfv2 track` on a recording of
  the synthetic rig, streaming and ONNX export; a starting point for fine-tuning experiments on a CPU.'
limitations: 'Trained on the synthetic rig only: it has never seen a real person or a real headset image and will
  not work on real recordings. It was trained for one camera rig (synthetic_egobody3m at 64x96); another headset
  needs its own rig file and fine-tuning. Its accuracy is that of a 7-minute CPU run, far from the paper''s EgoBody3M
  numbers. Not for safety-critical use.'
metrics:                         # measured by metrics_command; equal to config.json's (a test checks it)
  mpjpe: 8.285852825583353
  mpjve: 1.0832274269077722
  pa_mpjpe: 6.62042473717393
  mpjpe_wrists: 16.052994663895515
  mpjpe_shoulders: 3.1147220003669527
  mpjpe_legs: 7.53234845659213
  mpjpe_feet: 13.37890422983959
  nll: -6.360628884477891
  coverage_1sigma: 0.267578125
  coverage_2sigma: 0.5637019230769231
metrics_dataset: "the synthetic rig's test split (8 held-out subjects and motions, streamed frame by frame, 8 sequences of 32 frames at 64x96, data seed 0, recipe synthetic_small), headset frame"
metrics_command: "epfv2 evaluate epfv2-small.synth"
reproduce:
  - epfv2 fit --config synthetic_heatmap      # stage 1: heatmap pre-training of the encoder
  - epfv2 fit --config synthetic_small        # stage 2: the decoder and heads, encoder frozen
  - epfv2 evaluate runs/synthetic_small/checkpoints/last.ckpt --out runs/synthetic_small/metrics.json
  - epfv2 publish runs/synthetic_small/checkpoints/last.ckpt --name epfv2-small.synth --repo-id epfv2-zoo/epfv2-small.synth --metrics-file runs/synthetic_small/metrics.json --out epfv2_zoo/weights/epfv2-small.synth --bundle
  - epfv2 evaluate epfv2-small.synth          # the bundled weights, the same numbers
