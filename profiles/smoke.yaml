# The tiny profile of `make smoke` and the end-to-end test: the whole DVC pipeline, every variant, in minutes.
# Deep-merged onto params.yaml (pipeline/core/profiles.py); it proves that the stages fit together, not that models learn.
download:
  synthetic:
    flights: 6               # 2/2/2 over part1-3: 5 flight ids (one seen by both cameras), each split gets frames
    seconds: 12
    width: 256               # AOT's pixel pitch kept: half the default frame, half its field of view
    height: 216
    hfov_deg: 7.09
    vfov_deg: 5.99
split:
  candidates: 20
train:
  input_size: 32             # the smallest YOLOX input (stride 32): the stages' compute is a small share of the run
  crop: null                 # whole frames
  epochs: 1
  batch: 4
  warmup_epochs: 0.5
  no_aug_epochs: 0
  workers: 0
runtime:
  runs: 2
  rounds: 2
  warmup: 1
seeds: [0, 1]                # two seeds: the seed dimension and the verdicts over seeds x flights run end to end
