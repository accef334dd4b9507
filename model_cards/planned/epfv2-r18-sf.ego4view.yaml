# Facts of the weight 'epfv2-r18-sf.ego4view': its registry record (epfv2_zoo/hub/records.py reads it) and its model card's
# text (model_cards/template.md). Schema: the docstring of epfv2_zoo/hub/records.py.
name: epfv2-r18-sf.ego4view
architecture: epfv2-r18-sf
# No weights exist yet: nothing has been trained or pushed. `epfv2_zoo.load("epfv2-r18-sf")` still loads a local
# install of the repo id (e.g. made by `epfv2 demo`) from the Hugging Face cache.
status: not yet trained
repo_id: epfv2-zoo/epfv2-r18-sf.ego4view
revision: null
files:
  config.json: null
  model.safetensors: null
  rig.json: null
rig: ego4view
training_data: Ego4View-Syn (synthetic RGB renderings of 4 head-mounted cameras, 16 joints; EgoRear authors) - synthetic,
  not real-world captures.
datasets: []
teacher: null
license: apache-2.0
license_name: null
license_link: null
summary: 'Single-frame EgoPoseFormer v2 for Ego4View (supplementary): ResNet-18, 4 RGB views at 256x256, image query,
  1 + 2 decoder layers, keypoint refinement head, 16 joints, no temporal attention.'
intended_use: Research on single-frame egocentric 3D pose from 4 RGB head-mounted views (Ego4View-style rigs).
limitations: 'Trained on Ego4View-Syn only, it has never seen a real person or a real headset image; expect a large domain gap on real captures until fine-tuned
  on real data. Trained for one camera rig: another headset needs its own rig file and fine-tuning. Accuracy is
  not validated for safety-critical use.'
# Empty until trained and measured: the card then says "not yet measured".
metrics: {}
metrics_dataset: null
metrics_command: null
