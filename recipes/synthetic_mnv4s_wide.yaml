# synthetic_mnv4s on the wider procedural motion without crawling and jumping (the held_out split), from the same
# synthetic_heatmap_mnv4s encoder: whether a wider training repertoire brings the held-out kinds within the issue's
# 1.5x of the in-kind error (synthetic_mnv4s, trained on the classic ten: 2.04x; docs/results/weights.md).
#   epfv2 fit --config synthetic_heatmap_mnv4s
#   epfv2 fit --config synthetic_mnv4s_wide
#   epfv2 evaluate --model runs/synthetic_mnv4s_wide/checkpoints/last.ckpt --split held_out
# Measured (docs/results/weights.md, fifth round): 8.35 cm on its test split (0.457 of the mean pose, goal 0.45),
# blank images 2.19x, wrists 1.79x, held-out kinds 1.30x (goal 1.5x).
base:
  - synthetic_mnv4s
trainer:
  max_steps: 9000                  # 6000 (synthetic_mnv4s): 0.457 of the mean pose, the goal 0.45 missed
data:
  init_args:
    config:
      motion_kinds: wide
      held_out_kinds: [crawl, jump]   # never in train/val/test; the held_out split holds only them
      held_out_sequences: 8        # sequences of the held_out split (epfv2 evaluate --split held_out)
