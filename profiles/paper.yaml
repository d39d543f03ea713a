# The paper's protocol ("Long Range Object-Level Monocular Depth Estimation for UAVs", chapter 4), for a user with
# internet, the disk for the AOT partial set (~500 GB for all parts) and a GPU. Apply it with
#   python -m pipeline.profiles params.yaml profiles/paper.yaml   (rewrites params.yaml)  then  dvc repro
download:
  source: s3                 # the public bucket, anonymous
  s3:
    parts: [part1, part2, part3]
    partial: true            # the "partial" set as provided by the authors (objects up to 700 m)
    flights: null
ingest:
  partial: true
fix_labels:
  min_range_m: 10.0          # ranges below 10 m are mislabels: range removed, box and class kept
  glitch_runs: flag          # the paper's rule only: glitch runs are flagged, their other ranges kept
subsample:
  keep_every: 5              # 10 Hz -> 2 Hz (20 % of the frames)
split:
  fractions: [0.6, 0.2, 0.2] # by flight sequence
shard:
  samples_per_shard: 2000
  bytes_per_shard: 4000000000
train:
  input_size: 2464           # 2448 x 2048 frames up-sampled (letterboxed here) to a square multiple of 32
  epochs: 15
  batch: 14                  # the paper: 14 over 2 RTX 3090
  warmup_epochs: 1
  no_aug_epochs: 2
  workers: 8
runtime:
  runs: 100
  warmup: 10
# Every depth variant trains jointly with the detector, as the paper does (the CPU default freezes the detector and
# fine-tunes the depth head only); starting from the 2d_only checkpoint stands in for the paper's COCO weights.
joint_training: &joint {epochs: 15, warmup_epochs: 1, no_aug_epochs: 2, trainable: all}
variants:
  direct_sl1: {train: *joint}
  direct_mse: {train: *joint}
  direct_berhu: {train: *joint}
  inverse_sl1: {train: *joint}
  inverse_mse: {train: *joint}
  log_sl1: {train: *joint}
  log_mse: {train: *joint}
  sigmoid_sl1: {train: *joint}
  sigmoid_mse: {train: *joint}
  relu_sl1: {train: *joint}
  relu_mse: {train: *joint}
  cls_ce: {train: *joint}
  cls_sa_sl1: {train: *joint}
  cls_sa_mse: {train: *joint}
  ordinal: {train: *joint}
