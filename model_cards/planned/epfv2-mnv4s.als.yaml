# Facts of the weight 'epfv2-mnv4s.als': its registry record (epfv2_zoo/hub/records.py reads it) and its model card's
# text (model_cards/template.md). Schema: the docstring of epfv2_zoo/hub/records.py.
name: epfv2-mnv4s.als
architecture: epfv2-mnv4s
# No weights exist yet: nothing has been trained or pushed. `epfv2_zoo.load("epfv2-mnv4s.als")` still loads a local
# install of the repo id (e.g. made by `epfv2 demo`) from the Hugging Face cache.
status: not yet trained
repo_id: epfv2-zoo/epfv2-mnv4s.als
revision: null
files:
  config.json: null
  model.safetensors: null
  rig.json: null
rig: synthetic_egobody3m
training_data: 'Labeled: The built-in synthetic egocentric rig (epfv2_zoo.data.synthetic: procedurally animated
  capsule bodies rendered through the simulated EgoBody3M-like 4-camera monochrome fisheye headset) - not real data.
  Unlabeled (pseudo-labeled by the teacher): clips from the same synthetic rig with their labels dropped - not real
  data.'
datasets: []
teacher: epfv2-dinov3-b.synth
# Conservative: the student learns from the pseudo-labels of a DINOv3-initialised teacher, so we apply
# the DINOv3 License's terms to it too until its reach over distilled students is clarified.
license: other
license_name: dinov3-license
license_link: https://ai.meta.com/resources/models-and-libraries/dinov3-license/
summary: 'The MobileNetV4-Conv-Small EgoPoseFormer v2 (4 monochrome headset cameras, EgoBody3M''s 26-joint body,
  headset query, 16-frame causal window) trained as the student of the auto-labeling system (ALS): ground truth
  plus the teacher''s pseudo-labels, with uncertainty distillation (Eq. 12). Only the student''s weights are published.'
intended_use: 'Research and prototyping of egocentric 3D body tracking from headset cameras: batch inference on
  clips or frame-by-frame streaming (`model.stream(rig)`), and a starting point for fine-tuning on a new headset.'
limitations: 'Trained on the synthetic rig only, it has never seen a real person or a real headset image; expect a large domain gap on real captures until
  fine-tuned on real data. Trained for one camera rig: another headset needs its own rig file and fine-tuning. Accuracy
  is not validated for safety-critical use. Use and redistribution are bound by the DINOv3 License, not Apache-2.0.'
# Empty until trained and measured: the card then says "not yet measured".
metrics: {}
metrics_dataset: null
metrics_command: null
