# Facts of the weight 'epfv2-r50.synth': its registry record (epfv2_zoo/hub/records.py reads it) and its model card's
# text (model_cards/template.md). Schema: the docstring of epfv2_zoo/hub/records.py.
name: epfv2-r50.synth
architecture: epfv2-r50
# No weights exist yet: nothing has been trained or pushed. `epfv2_zoo.load("epfv2-r50")` still loads a local
# install of the repo id (e.g. made by `epfv2 demo`) from the Hugging Face cache.
status: not yet trained
repo_id: epfv2-zoo/epfv2-r50.synth
revision: null
files:
  config.json: null
  model.safetensors: null
  rig.json: null
rig: synthetic_egobody3m
training_data: 'The built-in synthetic egocentric rig (epfv2_zoo.data.synthetic: procedurally animated capsule bodies
  rendered through the simulated EgoBody3M-like 4-camera monochrome fisheye headset) - not real data.'
datasets: []
teacher: null
license: apache-2.0
license_name: null
license_link: null
summary: EgoPoseFormer v2 with a ResNet-50 image encoder (4 monochrome headset cameras, EgoBody3M's 26-joint body,
  headset query, 16-frame causal window); the paper's larger CNN variant.
intended_use: 'Research and prototyping of egocentric 3D body tracking from headset cameras: batch inference on
  clips or frame-by-frame streaming (`model.stream(rig)`), and a starting point for fine-tuning on a new headset.'
limitations: 'Trained on the synthetic rig only, it has never seen a real person or a real headset image; expect a large domain gap on real captures until
  fine-tuned on real data. Trained for one camera rig: another headset needs its own rig file and fine-tuning. Accuracy
  is not validated for safety-critical use.'
# Empty until trained and measured: the card then says "not yet measured".
metrics: {}
metrics_dataset: null
metrics_command: null
