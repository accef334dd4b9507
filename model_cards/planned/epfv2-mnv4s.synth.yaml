# Facts of the weight 'epfv2-mnv4s.synth': its registry record (epfv2_zoo/hub/records.py reads it) and its model card's
# text (model_cards/template.md). Schema: the docstring of epfv2_zoo/hub/records.py.
name: epfv2-mnv4s.synth
architecture: epfv2-mnv4s
# The repo folder ships inside the package (epfv2_zoo/weights/epfv2-mnv4s.synth/): `epfv2_zoo.load` reads it offline
# through the Hugging Face cache, with the sha256 of every file checked against the lines below.
status: not yet trained
repo_id: epfv2-zoo/epfv2-mnv4s.synth
revision: null
files:
  config.json: null
  model.safetensors: null
  rig.json: null
rig: synthetic_egobody3m
training_data: 'The built-in synthetic egocentric rig (epfv2_zoo.data.synthetic: procedurally animated capsule bodies
  rendered through the simulated EgoBody3M-like 4-camera monochrome Double Sphere headset, 128x160 px per view) - not
  real data. The motion is the classic ten activities with limb layers: arm and leg motion drawn on its own clock, which
  the headset trajectory does not announce (epfv2_zoo/data/synthetic/motion_layers.py). Two stages, as in the paper:
  the MobileNetV4-S image encoder was first trained from random initialisation on 2D joint heatmaps of the synthetic
  views of 1024 sequences (recipe synthetic_heatmap_mnv4s, 4000 steps), then frozen while the EPFv2 decoder and heads
  trained on 192 synthetic sequences (recipe synthetic_mnv4s, 6000 steps), both on 2 CPU cores.'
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
  from the paper''s EgoBody3M numbers. Not for safety-critical use.'
# Empty until trained and measured: the card then says "not yet measured".
metrics: {}
metrics_dataset: null
metrics_command: null
