# The embedded default profile: a synthetic AOT tree and every variant over the training seeds of `seeds`, sized for
# a 2-core CPU machine (its measured cost: docs/HISTORY.md). profiles/paper.yaml records the paper's protocol.
# Why each value is what it is, with the runs that decided it: docs/HISTORY.md "Decisions".

# The profile applied to this file (written by `python -m pipeline.core.profiles`, e.g. paper); null: the embedded
# default. REPORT.md names it.
profile: null

download:
  source: synthetic        # synthetic | s3 | local
  out: data/raw
  synthetic:               # the embedded default (pipeline/sources/synthetic): a generated AOT tree, quirks included
    seed: 7                # same seed -> byte-identical tree; every flight has its own seed from (seed, part, index)
    # One ground truth per part. part1 and part2 are camera 0 and share no flight id; part3 is camera 1 (about 57
    # degrees to the right) and re-records every 2nd of its flights from part1/part2 under the same flight id
    # (AOT: 716 of 1,531), so the default exercises the split by flight id across parts.
    parts: [part1, part2, part3]
    flights: 84            # in all parts together (spread evenly): 70 flight ids, 66 with an encounter, split
                           # 40/13/13 (the flight bootstrap needs many test flights; AOT's test split has ~150);
                           # 1,126 train frames after subsample and split
    seconds: 16            # per flight, at 10 Hz (AOT's sequences are about 120 s): more, shorter flights for about
                           # the frame budget of 24 x 60 s, each still holding one encounter
    images: true           # false: labels only (ground truth + valid encounters, no PNGs; for benchmarks)
    # The default camera: AOT's pixel pitch (about 0.48 mrad/px, its 2448 x 2048 px over 67.8 x 56.8 deg) on a
    # smaller 320 x 268 px frame (AOT's aspect), i.e. an 8.9 x 7.4 deg crop of AOT's field of view: objects have
    # AOT's pixel sizes (a 10 m aircraft at 700 m is about 30 px, a bird 4-6 px) and the frame IS the 320 px training
    # input: the letterbox ratio is 1, nothing is downscaled. The datasheet says what the narrow view costs.
    # AOT's own camera: width 2448, height 2048, hfov_deg 67.8, vfov_deg 56.8.
    width: 320             # frame width, px
    height: 268            # frame height, px
    hfov_deg: 8.86         # horizontal field of view, degrees (pinhole)
    vfov_deg: 7.43         # vertical field of view, degrees
    workers: 2             # processes building flights (the bytes do not depend on it)
    defects: null          # planted label defects with a known truth (pipeline/sources/synthetic/defects.py: the
                           # kinds, each rate per its unit), written to planted_defects.csv beside the tree; null:
                           # none. profiles/planted.yaml plants them (docs/REVIEW.md "Measured on planted defects")
  s3:                      # the real dataset (pipeline/sources/s3/); needs internet, no AWS account
    bucket: airborne-obj-detection-challenge-training
    parts: [part1]
    partial: true          # true: only the partial set's frames (the paper's); false: every image
    flights: null          # null: all flights; N: the first N flight ids (sorted) of each part
    workers: 16            # parallel transfers
    attempts: 10           # tries per request (botocore standard retries) and per object
    endpoint_url: null     # null: AWS (or $AWS_ENDPOINT_URL); e.g. http://127.0.0.1:5000 for a local server
    profile: null          # null: anonymous (unsigned) requests
  local:                   # an existing copy on disk, used in place (pipeline/sources/local.py)
    root: null             # folder holding part1/ ...; null: the copy is already at download.out
    parts: [part1]
    partial: true
    flights: null
    workers: 4             # parallel verification (MD5) threads
    hash: true             # false: completeness checks only, no MD5s

# ingest (pipeline/curation/ingest.py): ground truth -> data/interim/{frames,objects,rejects}.parquet.
ingest:
  partial: true            # true: the paper's partial set (starter kit semantics): flights with a valid encounter,
                           # and in them the frames within [framemin, framemax] of an encounter; false: everything
  strict: false            # true: the first invalid record fails the stage (file, record, problem); false: it goes
                           # to data/interim/rejects.parquet with its reason
  box_tolerance_px: 0.0    # how far (px) a box may reach outside the image before it is rejected
  batch_mib: 8             # entities parsed per batch (bounds memory; the outputs do not depend on it)
  match_manifest: true     # true: only frames whose image data/raw/manifest.parquet lists (what download fetched);
                           # the others count as not_downloaded; false: every frame (a labels-only tree)
  workers: 2               # threads parsing flights (the outputs do not depend on it)

# fix_labels (pipeline/curation/rules.py, every rule in one place); one audit row per fix or flag.
fix_labels:
  min_range_m: 10.0        # the paper: ranges below this are mislabels -> range removed, box and class kept
  max_range_rate_mps: 100.0  # flag when the range changes faster than this between labelled frames (AOT closing
                           # speeds reach ~70 m/s; +30 m/s margin) ...
  range_noise_m: 5.0       # ... by more than this much on top (GPS/label noise over short steps)
  clip_margin_px: 0.5      # flag a box within this distance of the image border (the object is probably cut off)
  # Glitch runs (docs/AOT.md): every real range below 10 m sits inside a run of one object whose range jumps between
  # ~0 m and ~1.2 km, 20+ steps faster than 300 m/s; a real closing speed stays below ~100 m/s.
  glitch_rate_mps: 300.0   # a range step faster than this (|dr| / dt, dt from the timestamps) is a glitch step
  glitch_min_steps: 20     # a run needs at least this many glitch steps ...
  glitch_max_gap_s: 2.0    # ... each within this many seconds of the previous one
  glitch_runs: drop_range  # flag | drop_range. The default drops: the 10 m rule alone leaves the run's other
                           # (bogus, ~1 km) ranges in the training targets; the paper profile flags only
  placeholder_sizes_px: [[6, 6], [16, 16]]  # boxes of exactly these w x h (px) are AOT's fixed placeholders:
                           # flagged (column placeholder_box), still trained on
  decisions: review/decisions.csv  # reviewers' decisions (docs/REVIEW.md), applied after the rules; missing: none

# subsample (pipeline/curation/subsample.py): 10 Hz -> 2 Hz. The grid follows frame NUMBERS, not time or row order:
# a frame is kept iff frame % keep_every == phase, so kept frames are keep_every/10 s apart and a gap (missing or
# rejected frames) leaves a hole in the grid instead of shifting it.
subsample:
  keep_every: 5
  phase: 0

# split (pipeline/curation/split.py): flights -> data/curated/splits.csv. A flight is its flight id across parts
# (part3, camera 1, re-records part1/part2 flights): every (part, flight_id) row of one flight id gets one split.
split:
  strategy: balanced       # random | balanced: the best of `candidates` seeded assignments (least class + depth-bin
                           # divergence between the splits; reported in data/curated/split_metrics.json)
  seed: 0
  fractions: [0.6, 0.2, 0.2]  # train, val, test, by flight (sizes within one flight of these)
  candidates: 200
  pinned: null             # a part,flight_id,split CSV (e.g. the paper's list) to reuse as given; overrides strategy

shard:
  samples_per_shard: 1000         # a tar shard (and its Parquet twin) closes after this many samples ...
  bytes_per_shard: 500000000      # ... or before a sample would make the tar larger than this (bytes)
  parquet_row_group_size: 128     # rows per Parquet row group (fixed: same rows -> same bytes)
  embed_images: false             # true: the Parquet shards also carry the PNG bytes (self-contained)
  strict: false                   # true: any quarantined frame (missing/corrupt image) fails the stage
  workers: 1                      # processes writing shards (one shard each at a time); the bytes do not depend on it

# export (pipeline/export/, docs/EXPORTS.md): the curated splits for other tools -> data/exports/ (`aotdepth export`
# does the same by hand). COCO: coco/<split>.json; YOLO: yolo/data.yaml, labels/<split>/<key>.txt, ranges/<split>.csv.
export:
  formats: [coco, yolo]           # any of coco, yolo
  splits: [train, val, test]
  images: none                    # none: paths into data/raw only; link | copy: DVC would then cache every image
  quarantine_flags: true          # COCO images carry 'quarantined' (the shard manifest's reason, or null)

# suspects (pipeline/review/, docs/REVIEW.md "Suspects queue"): ranked suspect labels -> results/review/suspects.*.
# Each suspect's r = how many times past its check's threshold the evidence lies; score = r / (1 + r).
suspects:
  hfov_deg: null           # horizontal field of view (deg) for focal_px = (width / 2) / tan(hfov / 2), width from
                           # frames.parquet; null: the data's camera (download.synthetic.hfov_deg for the synthetic
                           # source, AOT's 67.8 otherwise, i.e. about 1820 px at 2448 px)
  size_min_factor: 2.0     # size_vs_range: implied size (range x max(w, h) / focal) this many times off the class's
  size_min_z: 4.0          # median (log space) AND this robust z (MAD x 1.4826); placeholder/clipped boxes excluded
  size_min_objects: 20     # a class needs this many ranged, real-size boxes for its median
  box_max_rate_deg_s: 20.0 # box_jump: the centre may move focal x (this rate + object speed / range) x dt ...
  box_object_speed_mps: 100.0  # ... (the range term only where both frames have a range) ...
  box_noise_px: 8.0        # ... + this much
  range_window: 3          # range_outlier: rolling median over the frame and this many ranged frames each side
  range_min_factor: 1.5    # suspect when this many times off the median (log) AND further than
  range_max_rate_mps: 100.0  # this speed x half the window's time span
  range_noise_m: 5.0       # + this much
  detector_variant: 2d_only  # detector_disagrees: cleanlab ObjectLab on this variant's val/test detections
  seed: 0                  # the training seed whose predictions both model checks read
  detector_max_quality: 0.25   # a label with cleanlab swap or bad-location quality <= this is suspect
  detector_swap_min_score: 0.95  # detections above this score may contradict a label's class (cleanlab's default)
  detector_box_min_score: 0.5    # same-class detections above this score judge a label's box (cleanlab's default)
  depth_match_iou: 0.5     # depth_disagrees: each depth variant's detection of highest IoU >= this ...
  depth_min_score: 0.3     # ... and score >= this is its estimate for the label
  depth_min_factor: 2.0    # suspect when even the closest estimate is this many times off the label's range ...
  depth_min_variants: 1    # ... and at least this many variants matched the label
  # The track checks (pipeline/review/tracks.py):
  stretch_max_frames: 8    # range_stretch: up to this many ranged frames entered and left by impossible steps
  spike_accel_mps2: 50.0   # ... or one frame bending its track more than this acceleration (and range_min_factor)
  track_min_frames: 6      # track_range: a track's range judged whole on this many usable frames ...
  track_min_factor: 1.5    # ... scaled: its implied size this many times off its class's median
  track_offset_min_m: 60.0 # ... offset: range = a / side + b with |b| at least this ...
  track_offset_min_z: 4.0  # ... and this many standard errors
  box_shift_factor: 0.75   # box_outlier: a centre this many box sides off its track's real neighbours ...
  box_size_factor: 1.6     # ... or a size this many times off theirs
  box_min_side_px: 8.0     # ... (a side of at least this much)
  box_max_gap_s: 2.0       # ... neighbours within this many seconds
  placeholder_min_factor: 2.5  # placeholder_small: the object this many times the placeholder's side
  switch_factor: 3.0       # id_switch: keeping the ids moves the boxes this many times more than exchanging them
  gap_max_s: 3.0           # track_gap, id_fragment, detector_overlooked: a gap inside a track of at most this long
  vote_min_score: 0.3      # track_class: each label's best detection (IoU >= vote_min_iou) votes with its score
  vote_min_iou: 0.3
  track_class_min_share: 0.6   # ... another class wins with this share of the votes (odds against the track's)
  track_class_min_frames: 3    # ... over at least this many voting frames
  overlooked_min_score: 0.3    # detector_overlooked: a detection this confident in a track's gap ...
  overlooked_min_iou: 0.2      # ... on the interpolated box, explained by no label of the frame
  crossfit_folds: 0        # stage crossfit (models/crossfit.py): detectors on folds of the train flights score the
                           # flights they did not see, so the model checks judge train labels too; 0: none (the
                           # default: it costs about one more detector training, docs/REVIEW.md). profiles/planted.yaml: 2
  top_n: 30                # rows shown in results/review/suspects.md

# review (pipeline/review/page.py, docs/REVIEW.md): the static review page results/review/page/index.html.
review:
  max_items: 300                  # items on the page (fixes first, then suspects by rank, flags, decisions);
                                  # the page says how many were left out

# detector@<seed> and train@<variant> (models/train.py, models/engine/): YOLOX-Tiny as YOLOX trains it, sized for
# the 2-core CPU default: 2d_only 6 epochs of 160 px windows of the train frames per seed (native 320 x 268 frames
# in the 320 letterbox), each depth variant one epoch of head-only steps from its seed's 2d_only checkpoint, on the
# stem features features@<seed> cached once. A variant's `train:` block overrides keys of this section.
train:
  input_size: 320            # square letterbox side (multiple of 32); synthetic frames 320 x 268: native scale
  crop: 160                  # train on 160 x 160 windows of that input, each around one of the frame's objects, at
                             # the same scale (models/data.py crop_window); prediction sees whole frames. A quarter of
                             # the pixels, so more epochs in the budget; null: whole frames (profiles/paper.yaml)
  crop_small_power: 0.0      # the window's object is drawn with probability ~ (box side)^-p (side: sqrt of the box
                             # area); 0: uniformly
  epochs: 6                  # the detector's epochs (a depth variant's own are in its `train:` block)
  batch: 8                   # the global batch (split over the ranks under torchrun)
  lr_per_image: 0.00015625   # YOLOX's 0.01 per 64 images
  warmup_epochs: 1           # quadratic warm-up, then cosine to min_lr_ratio * lr
  min_lr_ratio: 0.05
  no_aug_epochs: 1           # final epochs: augmentation off, L1 box loss on, constant min lr
  weight_decay: 0.0005       # conv weights only (not BN, not biases)
  momentum: 0.9              # SGD, nesterov
  ema_decay: 0.99            # the predicting weights: an EMA whose decay after n steps is ema_decay * (1 - exp(-n /
  ema_ramp: 100              # ema_ramp)): about the last 100 steps of a run of ~850 (YOLOX's 0.9998 / 2000 suit
                             # 10^5 steps: profiles/paper.yaml)
  augment:                   # depth-safe only: no scale augmentation (it would change apparent distance)
    hflip: 0.5               # probability
    translate: 0.1           # max shift, fraction of input_size
    brightness: 0.1          # max additive change, fraction of 255
    contrast: 0.2            # gain in [1 - c, 1 + c]
  workers: 0                 # data-loader worker processes per rank (0: none); results do not depend on it. On 2
                             # cores 0 is fastest (the workers compete with torch's threads); on a GPU machine 4-8
  trainable: all             # all | depth_head (detector frozen, only the depth head learns)
  resize: letterbox          # letterbox (keep aspect, pad grey) | stretch (each axis to input_size, the paper's)
  device: auto               # auto (CUDA when present) | cpu | cuda | cuda:N; not part of the resume fingerprint
  precision: fp32            # fp32 | fp16 (CUDA, with GradScaler) | bf16 (autocast; the loss stays fp32) | auto
                             # (fp16 on CUDA, bf16 on a CPU with native bf16 instructions, else fp32). The depth
                             # heads keep fp32: bf16's 8-bit mantissa would round a 700 m range by ~2 m
  channels_last: true        # NHWC memory format: faster convolutions on recent GPUs and on CPUs
                             # (bench_reference --channels-last); false: NCHW (other rounding)
  sync_bn: false             # SyncBatchNorm across DDP ranks (CUDA only)
  launcher: python           # runs `<launcher> -m stages.detector` / `stages.train`: python (one process) or e.g.
                             # "torchrun --standalone --nproc_per_node 2" (DDP over 2 GPUs; batch stays the global one)
  dist_timeout_s: 600        # a DDP collective waiting longer than this fails the run (a dead rank never hangs it)
  val_split: val             # after epochs, rank 0 scores the EMA weights on this split (predict's defaults, IoU
                             # matching, the paper's grid; models/engine/validation.py): the val mAP/Fitness/MALE of
                             # results/curves/<variant>/seed<seed> (dvclive). null: no validation. Weights do not
                             # depend on it
  val_every: 3               # validate after every N-th epoch (and always after the last): a validation (val split,
                             # whole frames, fp32) costs about a third of a bf16 detector epoch here

# Prediction (models/predict.py) in features@<seed> (2d_only) and train@<variant> (each depth variant, from the
# cached frames): score = objectness x class probability; class-aware NMS.
predict:
  conf_threshold: 0.01
  nms_iou: 0.65
  max_detections: 100        # per frame (COCO maxDets)
  batch: 8
  splits: [test]             # the splits written to results/predictions/<variant>/seed<seed>/; the val scores of
                             # each variant are in its training curves (train.val_split); add val to evaluate on val
  device: auto               # auto | cpu | cuda | cuda:N (fp32 everywhere: evaluation does not depend on it)

# runtime (models/runtime.py): table 02's rows timed at batch 1 in one process, round by round: in each round every
# row makes `runs` timed calls in turn (the order rotating), and a row's figure is the median of its round medians,
# their range its spread (CUDA events on a GPU).
runtime:
  runs: 10                   # timed calls of each row per round
  rounds: 9                  # rounds
  warmup: 5                  # untimed calls of each row first
  seed: 0                    # whose checkpoints are timed (a seed changes the weights, not the network's speed)
  device: auto               # auto | cpu | cuda | cuda:N
  precision: auto            # auto (fp16 on CUDA, fp32 on the CPU) | fp32 | fp16
  models:                    # table 02's rows: name -> trained variant + bin interpolation timed with it
    2d_only: {variant: 2d_only, interpolation: none}
    sigmoid_sl1: {variant: sigmoid_sl1, interpolation: none}
    cls_sa_sl1: {variant: cls_sa_sl1, interpolation: none}
    cls_sa_sl1_sinfit: {variant: cls_sa_sl1, interpolation: sinfit}
    ordinal: {variant: ordinal, interpolation: none}

# The training seeds: dvc.yaml's seed dimension. Every variant trains once per seed (detector@<seed>, then
# train@<variant>-<seed> from that seed's detector), and every verdict of REPORT.md covers both the seeds and the
# test flights (pipeline/metrics/hierarchical.py). A variant's init may name its seed's checkpoint as {seed}.
seeds: [0, 1, 2, 3, 4]

# The depth variants of the registry below, in its order (dvc.yaml's foreach of train@<variant> needs them as a
# list; pipeline/core/variants.py checks that it names exactly the registry's variants with a depth head).
depth_variants:
  - direct_sl1
  - direct_mse
  - direct_berhu
  - inverse_sl1
  - inverse_mse
  - log_sl1
  - log_mse
  - sigmoid_sl1
  - sigmoid_mse
  - relu_sl1
  - relu_mse
  - cls_ce
  - cls_sa_sl1
  - cls_sa_mse
  - ordinal

# The variant registry (pipeline/core/variants.py). Each variant: depth (null: 2D only, else the depth codec spec of
# models/depth/codec.py), w_de (L = L_OD + w_de * L_DE), init (null, or its seed's 2d_only checkpoint
# results/checkpoints/2d_only/seed{seed}/last.pt: dvc.yaml trains it first), optional train overrides. Depth
# variants fine-tuned from 2d_only use `train: *depth_finetune` (below).
# How every depth variant fine-tunes from the 2d_only checkpoint on the CPU default: one epoch, the detector frozen
# and only the shared depth head trained (trainable: depth_head) from the stem features that features@<seed>
# cached once for all 15 heads; the 2D boxes stay identical to 2d_only's. The paper trains everything jointly
# (profiles/paper.yaml: trainable: all); init from 2d_only plays the role of the paper's COCO weights.
depth_finetune: &depth_finetune {epochs: 1, warmup_epochs: 0.1, no_aug_epochs: 0, trainable: depth_head}

variants:
  2d_only:
    depth: null
    w_de: 0.0
    init: null
    train: {precision: auto}   # the detector's forward in bf16 where the CPU has native bf16 (1.28x the fp32
                               # steps on the 2-core EPYC, docs/HISTORY.md "Decisions"), as YOLOX trains in fp16
                               # on GPUs; the depth heads fine-tuned from it keep train.precision
  # The 15 depth variants: the depth rows of the paper's table 00_results (docs/PAPER.md "Depth variants"). `depth`
  # is read by models/depth/codec.py build_codec, which rejects unknown keys. All fine-tune from the trained 2D-only
  # detector. w_de sets the depth head's learning rate (its gradient is w_de * dL_DE): scaled per family so that an
  # object's gradient starts near 1 (O(1) targets: Sigmoid, ReLU-like, bins, ordinal; metre-scale ones: Direct, Log;
  # Inverse on y = 100 m / d), then tuned on val Fitness as the paper tunes w_DE (docs/HISTORY.md "w_de").
  direct_sl1:
    depth: {head: regression, encoding: direct, loss: sl1}
    w_de: 100.0
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  direct_mse:
    depth: {head: regression, encoding: direct, loss: mse}
    w_de: 0.2
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  direct_berhu:
    depth: {head: regression, encoding: direct, loss: berhu, c_fraction: 0.2}
    w_de: 40.0
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  inverse_sl1:
    depth: {head: regression, encoding: inverse, loss: sl1, scale_m: 100.0}
    w_de: 3.0
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  inverse_mse:
    depth: {head: regression, encoding: inverse, loss: mse, scale_m: 100.0}
    w_de: 1.0
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  log_sl1:
    depth: {head: regression, encoding: log, loss: sl1}
    w_de: 1.0
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  log_mse:
    depth: {head: regression, encoding: log, loss: mse}
    w_de: 1.2
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  sigmoid_sl1:
    depth: {head: regression, encoding: sigmoid, loss: sl1, d_min: 0.0, d_max: 700.0}
    w_de: 4.0
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  sigmoid_mse:
    depth: {head: regression, encoding: sigmoid, loss: mse, d_min: 0.0, d_max: 700.0}
    w_de: 0.5
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  relu_sl1:
    depth: {head: regression, encoding: relu, loss: sl1, a: 100.0, b: 350.0}
    w_de: 1.0
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  relu_mse:
    depth: {head: regression, encoding: relu, loss: mse, a: 100.0, b: 350.0}
    w_de: 1.0
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  cls_ce:
    depth: {head: classification, encoding: bins, loss: ce}
    w_de: 2.0
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  # Soft-Argmax (softmax(beta * raw), beta = 3, as the paper writes it): its gradient vanishes on a one-hot
  # distribution, and the default init of the head's last conv gives one at the trained detector's foreground
  # anchors (entropy 0.23-0.34 of ln 8 = 2.08 nats before the first step). codec.initial_weight_gain() = 0 starts the
  # bin heads uniform (the trainer must apply it). w_de below were tuned on val with the saturated start.
  cls_sa_sl1:
    depth: {head: classification, encoding: bins, loss: sa_sl1, beta: 3.0}
    w_de: 5.0
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  cls_sa_mse:
    depth: {head: classification, encoding: bins, loss: sa_mse, beta: 3.0}
    w_de: 3.0
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune
  ordinal:
    depth: {head: ordinal, encoding: bins, loss: ordinal}
    w_de: 0.25
    init: results/checkpoints/2d_only/seed{seed}/last.pt
    train: *depth_finetune

# evaluate@<variant> (pipeline/metrics): COCO mAP@[.5:.95] and mAP@.5 (pycocotools: its own 10 IoU thresholds,
# maxDets 100); Fitness = max over (t_c, t_IoU) of F1_comb, the harmonic mean of mF1_OD and mF1_DE (docs/PAPER.md);
# MALE at that operating point. The defaults below are the paper's grid: t_c in {0.00, 0.01, ..., 1.00} (101),
# t_IoU in {0.50, 0.55, ..., 0.95} (10, COCO's values exactly).
evaluate:
  split: test
  t_c_step: 0.01                               # detections with score < t_c are dropped
  iou_thresholds: {start: 0.50, stop: 0.95, num: 10}
  interpolations: [equiangular, parabola, sinfit, maxfit, sinatanfit]   # pipeline/interpolation.py names
  interpolate_variants: [cls_ce, cls_sa_sl1, cls_sa_mse]                # depth_probs re-decoded with each
  matching: iou            # iou (COCO's, the paper's) | centre: a detection matches a truth whose centre lies
                           # within the radius below (AOT's 6 x 6 / 16 x 16 placeholder boxes); both are reported
  centre:                  # radius = max(radius_px, radius_factor x the truth box's larger side)
    radius_px: 8.0
    radius_factor: 0.5
  bootstrap:               # 95 % intervals by resampling the test FLIGHTS (flight id) with replacement
    samples: 1000          # resamples (the same draws for every variant: paired comparisons)
    seed: 0

# tables: the paper's tables 00_results, 01_results_interpolation and results/REPORT.md (stage tables); table
# 02_performance and results/RUNTIME.md come from stage runtime_table (measured, so kept out of REPORT.md).
tables:
  interpolation_variant: cls_sa_sl1      # the model of table 01 (the paper's SA/SL1)
  sinfit_runtime: cls_sa_sl1_sinfit      # runtime_table: the runtime.models row of table 02's "SA/SL1 & SinFit"
  latex_intervals: false   # true: also results/tables/<table>_pm.tex with the 95 % half-widths as \pm
