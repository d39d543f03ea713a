# The paper's figures 1 and 2 (written by the histograms stage), rendered by `dvc plots show` as images.
plots:
  - results/figures/01_class_histograms.png
  - results/figures/02_depth_histograms.png
  # MALE and detection recall per 100 m bin of every variant with 95 % flight-bootstrap intervals (stage tables)
  - results/per_range/per_range.png
  - results/per_range/per_range.csv:
      template: linear
      x: bin_m
      y: male_m
      title: MALE per 100 m bin (every variant)
# deps: a stage's code is its module's fingerprint data/code/<module>.txt (stage code_deps: the files of its import
# closure and their hashes, pipeline/core/code_deps.py), so an edit re-runs exactly the stages that run the edited
# file; then the data it reads. params: every params.yaml section its code reads (tests/test_dvc_deps.py checks it).
stages:
  code_deps:                            # every stage module's files and their hashes (data/code/<module>.txt)
    cmd: python -m stages.code_deps --out data/code
    deps:                               # every project file: `python -m stages.code_deps --update-dvc-yaml` writes it
      - models/__init__.py
      - models/assign/__init__.py
      - models/assign/simota.py
      - models/build.py
      - models/checkpoint.py
      - models/cli.py
      - models/crossfit.py
      - models/data.py
      - models/decode.py
      - models/depth/__init__.py
      - models/depth/classification.py
      - models/depth/codec.py
      - models/depth/distance_losses.py
      - models/depth/encodings.py
      - models/depth/ordinal.py
      - models/device.py
      - models/engine/__init__.py
      - models/engine/distributed.py
      - models/engine/dvclive_log.py
      - models/engine/ema.py
      - models/engine/feature_cache.py
      - models/engine/frozen.py
      - models/engine/identity.py
      - models/engine/loader.py
      - models/engine/loop.py
      - models/engine/run_record.py
      - models/engine/schedule.py
      - models/engine/state.py
      - models/engine/train_config.py
      - models/engine/validation.py
      - models/info.py
      - models/network/__init__.py
      - models/network/blocks.py
      - models/network/darknet.py
      - models/network/fuse.py
      - models/network/head.py
      - models/network/pafpn.py
      - models/network/yolox.py
      - models/nms.py
      - models/predict.py
      - models/predict_cli.py
      - models/runtime.py
      - models/train.py
      - models/yolox_loss.py
      - pipeline/__init__.py
      - pipeline/aot/__init__.py
      - pipeline/aot/batches.py
      - pipeline/aot/classes.py
      - pipeline/aot/encounters.py
      - pipeline/aot/facts.py
      - pipeline/aot/groundtruth.py
      - pipeline/aot/layout.py
      - pipeline/aot/stream.py
      - pipeline/cli.py
      - pipeline/core/__init__.py
      - pipeline/core/atomic.py
      - pipeline/core/code_deps.py
      - pipeline/core/errors.py
      - pipeline/core/hashing.py
      - pipeline/core/markdown.py
      - pipeline/core/params.py
      - pipeline/core/profiles.py
      - pipeline/core/variants.py
      - pipeline/core/yaml_roundtrip.py
      - pipeline/curation/__init__.py
      - pipeline/curation/audit.py
      - pipeline/curation/columnar.py
      - pipeline/curation/decisions.py
      - pipeline/curation/diff.py
      - pipeline/curation/diff_cli.py
      - pipeline/curation/divergence.py
      - pipeline/curation/downloaded.py
      - pipeline/curation/ingest.py
      - pipeline/curation/ranges.py
      - pipeline/curation/rules.py
      - pipeline/curation/schemas.py
      - pipeline/curation/split.py
      - pipeline/curation/splits_file.py
      - pipeline/curation/subsample.py
      - pipeline/curation/validate.py
      - pipeline/depthbins.py
      - pipeline/export/__init__.py
      - pipeline/export/card.py
      - pipeline/export/cli.py
      - pipeline/export/coco.py
      - pipeline/export/coco_results.py
      - pipeline/export/croissant.py
      - pipeline/export/exports.py
      - pipeline/export/images.py
      - pipeline/export/split_tables.py
      - pipeline/export/yolo.py
      - pipeline/interpolation.py
      - pipeline/metrics/__init__.py
      - pipeline/metrics/ap.py
      - pipeline/metrics/bootstrap.py
      - pipeline/metrics/by_class.py
      - pipeline/metrics/cli.py
      - pipeline/metrics/coco.py
      - pipeline/metrics/detections.py
      - pipeline/metrics/entropy.py
      - pipeline/metrics/evaluate.py
      - pipeline/metrics/evaluate_config.py
      - pipeline/metrics/fitness.py
      - pipeline/metrics/groundtruth.py
      - pipeline/metrics/hierarchical.py
      - pipeline/metrics/male.py
      - pipeline/metrics/matching.py
      - pipeline/metrics/plots.py
      - pipeline/metrics/predicted.py
      - pipeline/metrics/stage.py
      - pipeline/predictions.py
      - pipeline/reporting/__init__.py
      - pipeline/reporting/acceptance.py
      - pipeline/reporting/agreement.py
      - pipeline/reporting/claims.py
      - pipeline/reporting/claims.yaml
      - pipeline/reporting/comparisons.py
      - pipeline/reporting/datasheet.py
      - pipeline/reporting/figures.py
      - pipeline/reporting/inputs.py
      - pipeline/reporting/learning_figure.py
      - pipeline/reporting/over_seeds.py
      - pipeline/reporting/paper_tables.py
      - pipeline/reporting/per_range.py
      - pipeline/reporting/render.py
      - pipeline/reporting/report.py
      - pipeline/reporting/result_blocks.py
      - pipeline/reporting/runtime_table.py
      - pipeline/reporting/sample_size.py
      - pipeline/reporting/seed_variance.py
      - pipeline/reporting/table.py
      - pipeline/reporting/tables_config.py
      - pipeline/reporting/training_curves.py
      - pipeline/review/__init__.py
      - pipeline/review/accept.py
      - pipeline/review/audit_cli.py
      - pipeline/review/items.json
      - pipeline/review/measure.py
      - pipeline/review/model_checks.py
      - pipeline/review/page.css
      - pipeline/review/page.html
      - pipeline/review/page.js
      - pipeline/review/page.py
      - pipeline/review/physics.py
      - pipeline/review/queue.py
      - pipeline/review/suspects.py
      - pipeline/review/tracks.py
      - pipeline/shards/__init__.py
      - pipeline/shards/manifest.py
      - pipeline/shards/parquet.py
      - pipeline/shards/quarantine.py
      - pipeline/shards/reader.py
      - pipeline/shards/records.py
      - pipeline/shards/tarwriter.py
      - pipeline/shards/writer.py
      - pipeline/sources/__init__.py
      - pipeline/sources/dispatch.py
      - pipeline/sources/download_cli.py
      - pipeline/sources/journal.py
      - pipeline/sources/local.py
      - pipeline/sources/manifest.py
      - pipeline/sources/s3/__init__.py
      - pipeline/sources/s3/client.py
      - pipeline/sources/s3/plan.py
      - pipeline/sources/s3/source.py
      - pipeline/sources/s3/transfer.py
      - pipeline/sources/selection.py
      - pipeline/sources/synthetic/__init__.py
      - pipeline/sources/synthetic/backdrop.py
      - pipeline/sources/synthetic/boxes.py
      - pipeline/sources/synthetic/camera.py
      - pipeline/sources/synthetic/cli.py
      - pipeline/sources/synthetic/defects.py
      - pipeline/sources/synthetic/frames.py
      - pipeline/sources/synthetic/generate.py
      - pipeline/sources/synthetic/labels.py
      - pipeline/sources/synthetic/raster.py
      - pipeline/sources/synthetic/render.py
      - pipeline/sources/synthetic/scene.py
      - pipeline/sources/synthetic/shapes.py
      - pipeline/sources/synthetic/trajectory.py
      - pipeline/sources/verify.py
      - requirements.lock
      - stages/__init__.py
      - stages/code_deps.py
      - stages/common.py
      - stages/crossfit.py
      - stages/detector.py
      - stages/download.py
      - stages/evaluate.py
      - stages/export.py
      - stages/features.py
      - stages/fix_labels.py
      - stages/histograms.py
      - stages/ingest.py
      - stages/review.py
      - stages/runtime.py
      - stages/shard.py
      - stages/split.py
      - stages/subsample.py
      - stages/suspects.py
      - stages/tables.py
      - stages/train.py
    outs:
      - data/code:
          cache: false
  download:
    cmd: python -m stages.download
    deps:
      - data/code/download.txt
    params:
      - download
    outs:
      - data/raw/manifest.parquet
  ingest:
    cmd: >-
      python -m stages.ingest --manifest data/raw/manifest.parquet --out data/interim
      --metrics-out data/interim/ingest_metrics.json
    deps:
      - data/code/ingest.txt
      - data/raw/manifest.parquet   # stands for the ground truth and valid-encounters files
    params:
      - ingest
    outs:
      - data/interim/frames.parquet
      - data/interim/objects.parquet
      - data/interim/rejects.parquet
      - data/interim/ranges.parquet   # the full range tracks (partial-set frames or not), for the glitch rule
    metrics:
      - data/interim/ingest_metrics.json
  fix_labels:
    cmd: >-
      python -m stages.fix_labels --frames data/interim/frames.parquet --objects data/interim/objects.parquet
      --ranges data/interim/ranges.parquet --objects-out data/interim/objects_fixed.parquet
      --fixes-out data/curated/label_fixes.parquet --metrics-out data/curated/fix_labels_metrics.json
    deps:
      - data/code/fix_labels.txt
      - data/interim/frames.parquet
      - data/interim/objects.parquet
      - data/interim/ranges.parquet
      - ${fix_labels.decisions}   # the reviewers' decisions (review/decisions.csv)
    params:
      - fix_labels
    outs:
      - data/interim/objects_fixed.parquet
      - data/curated/label_fixes.parquet
    metrics:
      - data/curated/fix_labels_metrics.json
  subsample:
    cmd: >-
      python -m stages.subsample --frames data/interim/frames.parquet --objects data/interim/objects_fixed.parquet
      --frames-out data/curated/frames.parquet --objects-out data/curated/objects.parquet
      --metrics-out data/curated/subsample_metrics.json
    deps:
      - data/code/subsample.txt
      - data/interim/frames.parquet
      - data/interim/objects_fixed.parquet
    params:
      - subsample
    outs:
      - data/curated/frames.parquet
      - data/curated/objects.parquet
    metrics:
      - data/curated/subsample_metrics.json
  split:
    cmd: >-
      python -m stages.split --frames data/curated/frames.parquet --objects data/curated/objects.parquet
      --splits-out data/curated/splits.csv --metrics-out data/curated/split_metrics.json
    deps:
      - data/code/split.txt
      - data/curated/frames.parquet
      - data/curated/objects.parquet
    params:
      - split
    outs:
      - data/curated/splits.csv:    # small, sorted, tracked by git: a change of split shows as a diff
          cache: false
    metrics:
      - data/curated/split_metrics.json
  shard:
    cmd: >-
      python -m stages.shard --curated data/curated --manifest data/raw/manifest.parquet --out data/shards
      --metrics-out results/metrics/shard.json
    deps:
      - data/code/shard.txt
      - data/curated/frames.parquet
      - data/curated/objects.parquet
      - data/curated/splits.csv
      - data/raw/manifest.parquet   # stands for the image files, which DVC never hashes
    params:                         # shard shapes the bytes; all six are provenance in croissant.json + README.md
      - download
      - ingest
      - fix_labels
      - subsample
      - split
      - shard
    outs:
      - data/shards                 # per split: tar + Parquet shards and manifest.json; croissant.json, README.md
    metrics:
      - results/metrics/shard.json:
          cache: false
  crossfit:                             # the train split's out-of-sample detections (docs/REVIEW.md)
    cmd: >-
      python -m stages.crossfit --curated data/curated --manifest data/raw/manifest.parquet --out results/crossfit
    deps:
      - data/code/crossfit.txt
      - data/curated/frames.parquet
      - data/curated/objects.parquet
      - data/curated/splits.csv
      - data/raw/manifest.parquet         # stands for the image files, which DVC never hashes
    params:
      - suspects.crossfit_folds
      - suspects.detector_variant
      - suspects.seed
      - train
      - predict
      - shard
      - variants
      - depth_variants
    outs:
      - results/crossfit
  suspects:                             # the queue of suspect labels (docs/REVIEW.md "Suspects queue")
    cmd: >-
      python -m stages.suspects --frames data/curated/frames.parquet --objects data/curated/objects.parquet
      --splits data/curated/splits.csv --fixes data/curated/label_fixes.parquet --predictions results/predictions
      --crossfit results/crossfit --queue-out results/review/suspects.parquet --page-out results/review/suspects.md
    deps:
      - data/code/suspects.txt
      - data/curated/frames.parquet
      - data/curated/objects.parquet
      - data/curated/splits.csv
      - data/curated/label_fixes.parquet
      - results/predictions               # every variant x seed val/test detections (suspects.seed is read)
      - results/crossfit                  # the train split's out-of-sample detections (none by default)
    params:
      - suspects
      - download.source                   # the camera when suspects.hfov_deg is null
      - download.synthetic.hfov_deg
      - variants                          # every variant's predictions; which are 2D-only
    outs:
      - results/review/suspects.parquet
      - results/review/suspects.md:
          cache: false
  review:
    cmd: >-
      python -m stages.review --audit data/curated/label_fixes.parquet --suspects results/review/suspects.parquet
      --objects data/interim/objects_fixed.parquet --frames data/interim/frames.parquet
      --manifest data/raw/manifest.parquet --out results/review/page
    deps:
      - data/code/review.txt
      - data/curated/label_fixes.parquet
      - ${fix_labels.decisions}           # a decision's own line is shown beside its audit rows
      - results/review/suspects.parquet
      - data/interim/objects_fixed.parquet
      - data/interim/frames.parquet
      - data/raw/manifest.parquet         # stands for the image files, which DVC never hashes
    params:
      - review
      - fix_labels.decisions
    outs:
      - results/review/page               # index.html + crops/*.png: open from disk, zip to send
  histograms:
    cmd: >-
      python -m stages.histograms --shards data/shards --curated data/curated
      --raw-manifest data/raw/manifest.parquet --figures-out results/figures --datasheet-out results/datasheet.md
    deps:
      - data/code/histograms.txt
      - data/curated/objects.parquet      # placeholder boxes per distance bin
      - data/shards/train/manifest.json   # the manifests change whenever a shard does
      - data/shards/val/manifest.json
      - data/shards/test/manifest.json
      - data/curated/splits.csv
      - data/curated/label_fixes.parquet
      - data/raw/manifest.parquet
    params:                               # the datasheet shows every section that shapes the data
      - download
      - ingest
      - fix_labels
      - subsample
      - split
      - shard
      - train.input_size                  # whether the network sees the frame at native scale
    outs:
      - results/figures
      - results/datasheet.md:
          cache: false
  export:                               # COCO and YOLO files of the curated splits (docs/EXPORTS.md)
    cmd: >-
      python -m stages.export --curated data/curated --shards data/shards --manifest data/raw/manifest.parquet
      --out data/exports
    deps:
      - data/code/export.txt
      - data/curated/frames.parquet
      - data/curated/objects.parquet
      - data/curated/label_fixes.parquet
      - data/curated/splits.csv
      - data/shards/train/manifest.json
      - data/shards/val/manifest.json
      - data/shards/test/manifest.json
      - data/raw/manifest.parquet         # stands for the images that export.images links or copies
    params:
      - export
    outs:
      - data/exports
  detector:                             # the 2D-only detector (variant 2d_only), one training per seed
    foreach: ${seeds}
    do:
      cmd: >-
        ${train.launcher} -m stages.detector --seed ${item} --shards data/shards/train --curated data/curated
        --checkpoints results/checkpoints/2d_only --curves results/curves/2d_only
      deps:
        - data/code/detector.txt
        - data/shards/train/manifest.json   # stands for the train shards
        - data/shards/val/manifest.json     # train.val_split's shards (the curves' val metrics)
        - data/curated/frames.parquet       # ... and their labels
        - data/curated/objects.parquet
        - data/curated/splits.csv
      params:
        - train
        - predict
        - variants.2d_only
        - depth_variants                    # the registry's check (pipeline/core/variants.py)
      outs:
        - results/checkpoints/2d_only/seed${item}:
            persist: true                   # an interrupted run resumes from last.pt
      metrics:
        - results/curves/2d_only/seed${item}/metrics.json:   # dvclive: the last epoch's losses, lr, val metrics
            cache: false
      plots:
        - results/curves/2d_only/seed${item}/plots/metrics:  # dvclive: one TSV per curve, x = epoch
            cache: false
            x: step
  features:                             # the frozen detector of one seed, run once for its 15 depth heads
    foreach: ${seeds}
    do:
      cmd: >-
        python -m stages.features --seed ${item} --checkpoints results/checkpoints/2d_only/seed${item}
        --shards data/shards --out data/features/seed${item} --predictions-out results/predictions/2d_only/seed${item}
      deps:
        - data/code/features.txt
        - results/checkpoints/2d_only/seed${item}
        - data/shards/train/manifest.json
        - data/shards/val/manifest.json
        - data/shards/test/manifest.json
      params:
        - train
        - predict
        - variants                          # which variants train with the detector frozen, and their schedule
        - depth_variants
      outs:
        - data/features/seed${item}:        # stem features + SimOTA assignments: regenerated, never cached
            cache: false
        - results/predictions/2d_only/seed${item}
  train:                                # each depth variant over every seed: its head from the seed's cache (or,
    foreach: ${depth_variants}          # in profiles/paper.yaml, the whole network), then its test predictions; a
    do:                                 # seed whose record shows the same inputs is kept (inputs.json)
      cmd: >-
        ${train.launcher} -m stages.train --variant ${item} --shards data/shards/train --curated data/curated
        --checkpoints results/checkpoints/${item} --curves results/curves/${item} --features data/features
        --predictions-out results/predictions/${item}
      deps:
        - data/code/train.txt
        - data/features                     # every seed's cache (features@<seed>)
        - results/checkpoints/2d_only       # every seed's detector: the init
        - data/shards/train/manifest.json
        - data/shards/val/manifest.json
        - data/shards/test/manifest.json
        - data/curated/frames.parquet
        - data/curated/objects.parquet
        - data/curated/splits.csv
      params:
        - train
        - predict
        - variants.${item}
        - depth_variants
        - seeds
      outs:                                 # seed<S>/ each; persist: the stage keeps a seed whose record is current
        - results/checkpoints/${item}:
            persist: true
        - results/predictions/${item}:
            persist: true
        - results/curves/${item}:           # dvclive's per seed (results/learning_curves plots them over seeds)
            cache: false
            persist: true
  runtime:                              # table 02: every row of runtime.models timed in one process, round by round
    cmd: >-
      python -m stages.runtime --shards data/shards/test --checkpoints results/checkpoints --out results/runtime
      --tables-out results/runtime_table --report-out results/RUNTIME.md
    deps:
      - data/code/runtime.txt
      - results/checkpoints             # the rows' variants at seed runtime.seed
      - data/shards/test/manifest.json
    params:
      - runtime
      - train.input_size
      - train.resize
      - predict
      - variants                        # the rows' variants (their depth heads and codecs; the 2D-only rule)
      - depth_variants
      - tables.sinfit_runtime           # checked against the rows
    outs:
      - results/runtime:                # <row>.json: measured, so never cached
          cache: false
      - results/runtime_table:          # 02_performance.{tex,md,csv}
          cache: false
      - results/RUNTIME.md:
          cache: false
  evaluate:                             # each variant on the test split, every seed of params seeds in one process
    foreach: ${variants}
    do:
      cmd: >-
        python -m stages.evaluate --variant ${key} --curated data/curated --predictions results/predictions
        --shards data/shards --metrics-out results/metrics --plots-out results/plots --bootstrap-out results/bootstrap
      deps:
        - data/code/evaluate.txt
        - results/predictions/${key}       # seed<S>/ of every seed: train@<variant>'s (features@<S>'s for 2d_only)
        - data/curated/frames.parquet
        - data/curated/objects.parquet
        - data/curated/splits.csv
        - data/shards/${evaluate.split}/manifest.json   # the predicted frames (quarantined ones left out)
      params:
        - evaluate
        - variants.${key}
        - seeds                             # the seeds scored (and refused outside them)
      metrics:
        - results/metrics/${key}:           # seed<S>.json per seed (`dvc metrics show` lists a folder's files)
            cache: false
      outs:
        - results/plots/${key}:             # seed<S>/: evaluation.json (`aotdepth evaluate --json`), the F1_comb
            cache: false                    # heat map, depth error and confusion (CSV, PNG)
        - results/bootstrap/${key}:         # seed<S>.json: every flight resample's values (paired)
            cache: false
  tables:
    cmd: >-
      python -m stages.tables --metrics results/metrics --bootstrap results/bootstrap
      --curves results/curves --figures results/figures --datasheet results/datasheet.md
      --tables-out results/tables --per-range-out results/per_range --curves-out results/learning_curves
      --report-out results/REPORT.md
    deps:
      - data/code/tables.txt
      - results/metrics
      - results/bootstrap
      - results/curves                  # the training curves' section of REPORT.md
      - results/figures
      - results/datasheet.md
    params:
      - tables
      - download
      - variants                  # the rows, and which variants trained with the detector frozen
      - profile
      - train.trainable
      - seeds                       # the seed dimension: every variant's metrics of every seed
      - depth_variants
    outs:
      - results/tables:
          cache: false
      - results/REPORT.md:
          cache: false
      - results/per_range:
          cache: false
      - results/learning_curves:        # val metrics against epoch, one line per seed, per variant
          cache: false
