# synthetic_mnv4s on the wider procedural motion without crawling and jumping (the held_out split), from the same
# synthetic_heatmap_mnv4s encoder: whether a wider training repertoire brings the held-out kinds within the issue's
# 1.5x of the in-kind error (synthetic_mnv4s, trained on the classic ten: 2.04x; docs/results/weights.md).
#   epfv2 fit --config synthetic_heatmap_mnv4s
#   epfv2 fit --config synthetic_mnv4s_wide
#   epfv2 evaluate --model runs/synthetic_mnv4s_wide/checkpoints/last.ckpt --split held_out
# The recipe of the bundled epfv2-mnv4s.synth (its card: epfv2_zoo/weights/epfv2-mnv4s.synth/README.md). Measured
# (docs/results/weights.md, sixth round): 9000 steps in 37 min on one core; 7.67 cm on its test split (0.42 of the
# mean pose), blank images 2.29x, wrists 1.92x, held-out kinds 1.47x (goal 1.5x).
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
