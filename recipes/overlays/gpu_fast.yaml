# Overlay: the speed switches for a GPU run, on top of any training recipe (a later --config merges over it):
#   epfv2 fit --config egobody3m_r18 --config overlays/gpu_fast
# Each changes results only by floating-point rounding, and each also runs on a CPU (tests/test_recipe_overlays.py
# runs it there on the tiny model), where bf16 may be slower than fp32 (no AVX512-BF16 / AMX).
trainer:
  precision: bf16-mixed            # bf16 autocast
model:
  init_args:
    optim:
      fused: true                  # torch's fused AdamW kernel
    performance:
      channels_last: true          # NHWC backbone weights: the layout GPU convolutions are fastest in
      compile_backbone: true       # torch.compile the backbone in place (names and checkpoints unchanged)
      compile_mode: null           # or max-autotune for long runs
