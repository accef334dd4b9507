# synthetic_heatmap on the wider procedural motion (running, jumps, kneeling, lying, crawling, throwing, dancing...;
# epfv2_zoo/data/synthetic/motion_kinds.py) without crawling and jumping, which make up the held_out split.
# Stage 1 of synthetic_small_wide (docs/results/motion_generalisation.md).
#   epfv2 fit --config synthetic_heatmap_wide
base:
  - synthetic_heatmap
data:
  init_args:
    config:
      motion_kinds: wide           # classic (the ten original kinds), wide (all of them) or a comma list
      held_out_kinds: [crawl, jump]
      held_out_sequences: 8        # sequences of the held_out split (epfv2 evaluate --split held_out)   # never in train/val/test; the held_out split holds only them
