# @package _global_
# Cart-pole at profile quick: sized so that one learned run (data, training, evaluation,
# planning) fits ~20 min on one AVX2 core in fp32 (docs/design.md, "Profiles"; the paper's
# 80-px images and 32-channel convs stay at profile paper). Chosen from the pilot in
# docs/results/table3.md. What it gives up: 40-px frames (the pole 2 px wide, drawn radius
# 0.1 m instead of 0.06), 16 conv channels instead of 32, fewer epochs.
env:
  physics:
    image_size: 40
    pole_radius: 0.1
  net:
    conv_channels: [16, 16, 16, 10]     # 40 -> 40 -> 20 -> 10 -> 5: 10 x 5 x 5 = 250 features
    decoder_channels: [16, 16, 16]      # 5 -> 10 -> 20 -> 40, then conv to 2 frames
profile:
  epochs: 14
