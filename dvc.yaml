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
# deps: every project file a stage's module imports (directly, lazily inside functions, or through a package
# __init__) is listed, as the file or a folder above it; params: every params.yaml section its code reads.
# tests/test_dvc_deps.py checks both, so a change of e.g. pipeline/depthbins.py re-runs every stage it feeds.
stages:
  download:
    cmd: python -m stages.download
    deps:
      - stages/download.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/core
      - pipeline/sources
      - pipeline/aot
      - pipeline/curation/__init__.py
      - pipeline/curation/columnar.py   # the selection reads the ground truth's batches as columns, as ingest does
      - pipeline/curation/downloaded.py
      - pipeline/curation/schemas.py
      - pipeline/curation/validate.py
    params:
      - download
    outs:
      - data/raw/manifest.parquet
  ingest:
    cmd: >-
      python -m stages.ingest --manifest data/raw/manifest.parquet --out data/interim
      --metrics-out data/interim/ingest_metrics.json
    deps:
      - stages/ingest.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/core
      - pipeline/sources/__init__.py
      - pipeline/sources/manifest.py
      - pipeline/curation/__init__.py
      - pipeline/aot
      - pipeline/curation/ingest.py
      - pipeline/curation/validate.py
      - pipeline/curation/columnar.py
      - pipeline/curation/downloaded.py
      - pipeline/curation/schemas.py
      - pipeline/curation/ranges.py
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
      - stages/fix_labels.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/core
      - pipeline/curation/__init__.py
      - pipeline/curation/rules.py
      - pipeline/curation/decisions.py
      - pipeline/curation/ranges.py    # reads the full range tracks (keys as codes)
      - pipeline/curation/schemas.py
      - pipeline/aot   # decisions check parts, flight ids and classes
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
      - stages/subsample.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/core
      - pipeline/curation/__init__.py
      - pipeline/curation/subsample.py
      - pipeline/curation/schemas.py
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
      - stages/split.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/core
      - pipeline/curation/splits_file.py
      - pipeline/curation/__init__.py
      - pipeline/curation/schemas.py
      - pipeline/aot
      - pipeline/curation/split.py
      - pipeline/curation/divergence.py
      - pipeline/depthbins.py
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
      - stages/shard.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/core
      - pipeline/aot
      - pipeline/shards
      - pipeline/export/__init__.py
      - pipeline/export/croissant.py   # data/shards/croissant.json
      - pipeline/export/card.py        # data/shards/README.md
      - pipeline/curation/__init__.py
      - pipeline/curation/rules.py     # the label rules, listed as provenance
      - pipeline/curation/schemas.py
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
  suspects:                             # the queue of suspect labels (docs/REVIEW.md "Suspects queue")
    cmd: >-
      python -m stages.suspects --frames data/curated/frames.parquet --objects data/curated/objects.parquet
      --splits data/curated/splits.csv --fixes data/curated/label_fixes.parquet --predictions results/predictions
      --queue-out results/review/suspects.parquet --page-out results/review/suspects.md
    deps:
      - stages/suspects.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/core
      - pipeline/curation/splits_file.py
      - pipeline/aot
      - pipeline/curation/__init__.py
      - pipeline/curation/schemas.py
      - pipeline/review/__init__.py
      - pipeline/review/physics.py
      - pipeline/review/model_checks.py
      - pipeline/review/suspects.py
      - pipeline/review/queue.py          # the queue's schema
      - pipeline/predictions.py
      - pipeline/metrics                  # matching.py (IoU); the package __init__ imports the rest
      - pipeline/shards                   # ... and what pipeline/metrics imports
      - pipeline/depthbins.py
      - pipeline/interpolation.py
      - data/curated/frames.parquet
      - data/curated/objects.parquet
      - data/curated/splits.csv
      - data/curated/label_fixes.parquet
      - results/predictions               # every variant x seed val/test detections (suspects.seed is read)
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
      - stages/review.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/core
      - pipeline/aot
      - pipeline/curation/__init__.py
      - pipeline/curation/audit.py        # the crops (_crop)
      - pipeline/curation/rules.py
      - pipeline/curation/schemas.py
      - pipeline/review/__init__.py
      - pipeline/review/page.py
      - pipeline/review/queue.py          # reads the suspects queue
      - pipeline/review/page.html         # the template, its CSS and script (inlined into index.html)
      - pipeline/review/page.css
      - pipeline/review/page.js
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
      - stages/histograms.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/core
      - pipeline/shards          # reads the shards' objects
      - pipeline/aot
      - pipeline/reporting
      - pipeline/depthbins.py
      - pipeline/curation/__init__.py
      - pipeline/curation/divergence.py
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
      - stages/export.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/core
      - pipeline/curation/splits_file.py
      - pipeline/export
      - pipeline/aot
      - pipeline/curation/__init__.py
      - pipeline/curation/schemas.py
      - pipeline/metrics                  # groundtruth.py reads splits.csv (the package __init__ imports the rest)
      - pipeline/shards                   # manifest.py: the quarantined frames
      - pipeline/depthbins.py             # ... and what those two packages import
      - pipeline/interpolation.py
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
        ${train.launcher} -m stages.train --variant 2d_only --seed ${item} --shards data/shards/train
        --curated data/curated --checkpoints results/checkpoints/2d_only/seed${item}
        --curves results/curves/2d_only/seed${item}
      deps:
        - stages/train.py
        - stages/predict.py                 # predict's settings (shared with train@ and features@)
        - models
        - stages/__init__.py
        - stages/common.py
        - pipeline/__init__.py
        - pipeline/core
        - pipeline/curation/__init__.py
        - pipeline/curation/splits_file.py
        - pipeline/shards          # decodes the training images
        - pipeline/aot
        - pipeline/depthbins.py    # bin targets and decoding
        - pipeline/metrics/__init__.py      # validation after epochs (models/engine/validation.py): the
        - pipeline/metrics/evaluate.py      # evaluation modules it imports, by file, so that a change of the
        - pipeline/metrics/ap.py            # report-only modules (stage.py, the CLI) re-runs no training
        - pipeline/metrics/bootstrap.py
        - pipeline/metrics/hierarchical.py
        - pipeline/metrics/coco.py
        - pipeline/metrics/detections.py
        - pipeline/metrics/entropy.py
        - pipeline/metrics/fitness.py
        - pipeline/metrics/groundtruth.py
        - pipeline/metrics/predicted.py
        - pipeline/metrics/male.py
        - pipeline/metrics/matching.py
        - pipeline/predictions.py
        - pipeline/interpolation.py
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
        - stages/features.py
        - stages/predict.py
        - models
        - stages/__init__.py
        - stages/common.py
        - pipeline/__init__.py
        - pipeline/core
        - pipeline/curation/__init__.py
        - pipeline/curation/splits_file.py
        - pipeline/metrics                  # the cached validation (models/engine/frozen.py)
        - pipeline/shards
        - pipeline/aot
        - pipeline/depthbins.py
        - pipeline/predictions.py
        - pipeline/interpolation.py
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
  train:                                # each depth variant x seed: its head from the cache (or, jointly trained
    matrix:                             # in profiles/paper.yaml, the whole network), then its test predictions
      variant: ${depth_variants}
      seed: ${seeds}
    cmd: >-
      ${train.launcher} -m stages.train --variant ${item.variant} --seed ${item.seed} --shards data/shards/train
      --curated data/curated --checkpoints results/checkpoints/${item.variant}/seed${item.seed}
      --curves results/curves/${item.variant}/seed${item.seed} --features data/features/seed${item.seed}
      --predictions-out results/predictions/${item.variant}/seed${item.seed}
    deps:
      - stages/train.py
      - stages/predict.py
      - models
      - stages/__init__.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/core
      - pipeline/curation/__init__.py
      - pipeline/curation/splits_file.py
      - pipeline/shards
      - pipeline/aot
      - pipeline/depthbins.py
      - pipeline/metrics                    # validation after epochs (models/engine/validation.py)
      - pipeline/predictions.py
      - pipeline/interpolation.py
      - data/features/seed${item.seed}
      - results/checkpoints/2d_only/seed${item.seed}   # the init (and the frozen detector) of this seed
      - data/shards/train/manifest.json
      - data/shards/val/manifest.json
      - data/shards/test/manifest.json
      - data/curated/frames.parquet
      - data/curated/objects.parquet
      - data/curated/splits.csv
    params:
      - train
      - predict
      - variants.${item.variant}
      - depth_variants
    outs:
      - results/checkpoints/${item.variant}/seed${item.seed}:
          persist: true
      - results/predictions/${item.variant}/seed${item.seed}
    metrics:
      - results/curves/${item.variant}/seed${item.seed}/metrics.json:
          cache: false
    plots:
      - results/curves/${item.variant}/seed${item.seed}/plots/metrics:
          cache: false
          x: step
  runtime:
    foreach: ${runtime.models}          # the paper's representative rows of table 02
    do:
      cmd: >-
        python -m stages.runtime --variant ${item.variant} --interpolation ${item.interpolation} --name ${key}
        --shards data/shards/test --checkpoints results/checkpoints/${item.variant}/seed${runtime.seed}
        --out results/runtime/${key}.json
      deps:
        - stages/runtime.py
        - models
        - pipeline/core
        - pipeline/interpolation.py
        - stages/__init__.py
        - stages/common.py
        - pipeline/__init__.py
        - pipeline/shards          # reads the test frame it times
        - pipeline/aot
        - pipeline/depthbins.py    # bin targets and decoding
        - pipeline/predictions.py
        - results/checkpoints/${item.variant}/seed${runtime.seed}
        - data/shards/test/manifest.json
      params:
        - train.input_size
        - train.resize
        - predict
        - runtime.runs
        - runtime.warmup
        - runtime.seed
        - variants.${item.variant}          # the variant timed (its depth head and codec)
        - depth_variants
        - runtime.device
        - runtime.precision
      outs:
        - results/runtime/${key}.json:
            cache: false
  evaluate:                             # each variant on the test split, every seed of params seeds in one process
    foreach: ${variants}
    do:
      cmd: >-
        python -m stages.evaluate --variant ${key} --curated data/curated --predictions results/predictions
        --shards data/shards --metrics-out results/metrics --plots-out results/plots --bootstrap-out results/bootstrap
      deps:
        - stages/evaluate.py
        - pipeline/metrics
        - pipeline/plot_templates
        - pipeline/interpolation.py
        - pipeline/depthbins.py
        - pipeline/predictions.py
        - pipeline/__init__.py
        - stages/__init__.py
        - stages/common.py
        - pipeline/core
        - pipeline/curation/splits_file.py
        - pipeline/aot
        - pipeline/shards                  # manifest.py (the package __init__ imports the rest)
        - pipeline/export/__init__.py      # COCO results JSON as predictions (a detector's results.json)
        - pipeline/export/coco_results.py
        - pipeline/export/split_tables.py  # ... its image and category ids
        - pipeline/curation/__init__.py
        - pipeline/curation/schemas.py
        - results/predictions/${key}       # seed<S>/ of every seed: the outs of train@<variant>-<S> (features@<S>)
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
  runtime_table:                        # table 02 and results/RUNTIME.md: measured, so kept out of tables' outputs
    cmd: >-
      python -m stages.runtime_table --runtime results/runtime --tables-out results/runtime_table
      --report-out results/RUNTIME.md
    deps:
      - stages/runtime_table.py
      - pipeline/reporting
      - pipeline/__init__.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/core
      - pipeline/depthbins.py
      - pipeline/interpolation.py
      - pipeline/metrics                 # the claims' paired differences (pipeline/reporting/seeded.py)
      - pipeline/aot
      - pipeline/curation/__init__.py
      - pipeline/curation/splits_file.py
      - results/runtime                  # results/runtime/<row>.json of every runtime@<row>
    params:
      - runtime.models              # table 02's rows (name -> variant, interpolation)
      - variants                    # the rows' 2D-only rule
      - tables.sinfit_runtime       # checked against the rows
    outs:
      - results/runtime_table:          # 02_performance.{tex,md,csv}
          cache: false
      - results/RUNTIME.md:
          cache: false
  tables:
    cmd: >-
      python -m stages.tables --metrics results/metrics --bootstrap results/bootstrap
      --curves results/curves --figures results/figures --datasheet results/datasheet.md
      --tables-out results/tables --per-range-out results/per_range --curves-out results/learning_curves
      --report-out results/REPORT.md
    deps:
      - stages/tables.py
      - pipeline/reporting
      - pipeline/__init__.py
      - stages/__init__.py
      - stages/common.py
      - pipeline/core
      - pipeline/curation/__init__.py
      - pipeline/curation/splits_file.py
      - pipeline/depthbins.py
      - pipeline/interpolation.py
      - pipeline/metrics                 # the bootstrap's interval rule (pipeline/reporting/comparisons.py)
      - pipeline/aot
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
