# The paper's protocol ("Long Range Object-Level Monocular Depth Estimation for UAVs", chapter 4), for a user with
# internet, the disk for the AOT partial set (~500 GB for all parts) and a GPU. Apply it with
#   python -m pipeline.core.profiles params.yaml profiles/paper.yaml   (rewrites params.yaml)  then  dvc repro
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
  input_size: 2464           # 2448 x 2048 frames up-sampled and slightly stretched to a square multiple of 32
  crop: null                 # whole frames, as the paper trains
  resize: stretch            # the paper stretches (each axis on its own); predict maps boxes back exactly
  epochs: 15
  batch: 14                  # the paper: 14 over 2 RTX 3090 (the global batch: 7 per GPU)
  warmup_epochs: 1
  no_aug_epochs: 2
  ema_decay: 0.9998          # YOLOX's EMA, made for runs of 10^4-10^5 steps like this one
  ema_ramp: 2000
  workers: 8                 # data-loader processes per GPU: decoding 2448 x 2048 PNGs keeps up with the GPU
  device: auto               # each torchrun rank takes its own GPU (LOCAL_RANK)
  precision: fp16            # autocast + GradScaler; the loss (SimOTA, IoU, depth) stays fp32
  channels_last: true
  sync_bn: true              # 7 images per GPU: BatchNorm statistics over the global batch of 14
  launcher: torchrun --standalone --nproc_per_node 2
  val_every: 5               # the val curve after epochs 5, 10 and 15 (rank 0 scores the whole val split ...)
  dist_timeout_s: 3600       # ... while the other ranks wait at the epoch's barrier: allow for it
predict:
  device: auto
runtime:
  runs: 20
  rounds: 10
  warmup: 10
  device: auto
  precision: fp16            # the paper's table 02: FP16, batch 1
# Every model gets the same schedule from the same start, as in the paper: each depth variant trains jointly with
# the detector for the same 15 epochs from the same init as 2D only (random, or the COCO weights given with
# --coco-weights), not from the 2d_only checkpoint: a head start from 2d_only would give depth variants 30 detector
# epochs against 2D only's 15 and bias table 00's 2D mAP column. (The CPU default fine-tunes from 2d_only instead.)
joint_training: &joint {epochs: 15, warmup_epochs: 1, no_aug_epochs: 2, trainable: all}
same_start: &same_start {init: null, train: *joint}
variants:
  direct_sl1: *same_start
  direct_mse: *same_start
  direct_berhu: *same_start
  inverse_sl1: *same_start
  inverse_mse: *same_start
  log_sl1: *same_start
  log_mse: *same_start
  sigmoid_sl1: *same_start
  sigmoid_mse: *same_start
  relu_sl1: *same_start
  relu_mse: *same_start
  cls_ce: *same_start
  cls_sa_sl1: *same_start
  cls_sa_mse: *same_start
  ordinal: *same_start
