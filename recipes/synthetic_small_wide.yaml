# synthetic_small on the wider procedural motion without crawling and jumping (the held_out split), from the
# synthetic_heatmap_wide encoder. Compared with synthetic_small (the bundled epfv2-small-synth) on the standard test
# split, the wide test split and the held-out kinds in docs/results/motion_generalisation.md.
#   epfv2 fit --config synthetic_heatmap_wide
#   epfv2 fit --config synthetic_small_wide
#   epfv2 evaluate runs/synthetic_small_wide/checkpoints/last.ckpt --split held_out
base:
  - synthetic_small
model:
  init_args:
    encoder_from: runs/synthetic_heatmap_wide/checkpoints/last.ckpt
data:
  init_args:
    config:
      motion_kinds: wide
      held_out_kinds: [crawl, jump]   # never in train/val/test; the held_out split holds only them
      held_out_sequences: 8        # sequences of the held_out split (epfv2 evaluate --split held_out)
