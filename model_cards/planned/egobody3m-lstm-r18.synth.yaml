# Facts of the weight 'egobody3m-lstm-r18.synth': its registry record (epfv2_zoo/hub/records.py reads it) and its model card's
# text (model_cards/template.md). Schema: the docstring of epfv2_zoo/hub/records.py.
name: egobody3m-lstm-r18.synth
architecture: egobody3m-lstm-r18
# No weights exist yet: nothing has been trained or pushed.
status: not yet trained
repo_id: epfv2-zoo/egobody3m-lstm-r18.synth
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
summary: 'EgoBody3M''s LSTM model (ECCV 2024), the Table 1 baseline, as a zoo architecture: per-view latent features and
  the headset-pose token into a 2-layer LSTM with a keypoint output, on EPFv2-r18''s ResNet-18 backbone and input
  (4 monochrome views at 256x320, 26 joints). The EgoBody3M recipe is egobody3m_lstm_r18 (the paper''s
  reproduction: 5.18 cm MPJPE).'
intended_use: 'Comparing egocentric 3D body tracking architectures (the EPFv2 paper''s Table 1) on the same
  data, rig, objective and metrics as EPFv2.'
limitations: 'A baseline for comparison, not a model to deploy. Trained on the synthetic rig only, it has never seen a
  real person or a real headset image. Trained for one camera rig: another headset needs its own rig file and
  fine-tuning. Accuracy is not validated for safety-critical use.'
# Empty until trained and measured: the card then says "not yet measured".
metrics: {}
metrics_dataset: null
metrics_command: null
