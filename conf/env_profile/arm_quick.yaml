# @package _global_
# The three-link arm at profile quick: sized so that one learned run fits ~20 min on one AVX2
# core in fp32 (docs/design.md, "Profiles"; the paper's 128-px images and 64/32-channel convs
# stay at profile paper). Chosen from the pilot in docs/results/table4.md. What it gives up:
# 64-px frames (links ~2 px wide), 16 conv channels instead of 64/32, 15,000 samples instead
# of 30,000, fewer epochs.
env:
  n_train: 15000
  physics:
    image_size: 64
  net:
    conv_channels: [16, 16, 16, 10]     # 64 -> 64 -> 32 -> 16 -> 8: 10 x 8 x 8 = 640 features
    decoder_channels: [16, 16, 16]      # 8 -> 16 -> 32 -> 64, then conv to 2 frames
profile:
  epochs: 10
