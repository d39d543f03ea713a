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
      - results/predictions               # every variant's val/test detections (predict@<variant>)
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
  train:
    foreach: ${variants}
    do:
      cmd: >-
        ${train.launcher} -m stages.train --variant ${key} --shards data/shards/train --curated data/curated
        --checkpoints results/checkpoints/${key} --curves results/curves/${key}
      deps:
        - stages/train.py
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
        - ${item.train_dep}                 # the init checkpoint folder of depth variants (2d_only: the manifest)
      params:
        - train
        - variants.${key}
      outs:
        - results/checkpoints/${key}:
            persist: true                   # an interrupted run resumes from last.pt
      metrics:
        - results/curves/${key}/metrics.json:   # dvclive: the last epoch's losses, lr, val metrics (dvc exp show)
            cache: false
      plots:
        - results/curves/${key}/plots/metrics:  # dvclive: one TSV per curve, x = epoch
            cache: false
            x: step
  predict:
    foreach: ${variants}
    do:
      cmd: >-
        python -m stages.predict --variant ${key} --shards data/shards --checkpoints results/checkpoints/${key}
        --out results/predictions/${key}
      deps:
        - stages/predict.py
        - models
        - pipeline/core
        - pipeline/predictions.py
        - stages/__init__.py
        - stages/common.py
        - pipeline/__init__.py
        - pipeline/shards          # reads the val/test shards
        - pipeline/aot
        - pipeline/depthbins.py    # bin targets and decoding
        - results/checkpoints/${key}
        - data/shards/val/manifest.json
        - data/shards/test/manifest.json
      params:
        - train.input_size
        - train.resize
        - predict
        - variants.${key}
      outs:
        - results/predictions/${key}
  runtime:
    foreach: ${runtime.models}          # the paper's representative rows of table 02
    do:
      cmd: >-
        python -m stages.runtime --variant ${item.variant} --interpolation ${item.interpolation} --name ${key}
        --shards data/shards/test --checkpoints results/checkpoints/${item.variant} --out results/runtime/${key}.json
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
        - results/checkpoints/${item.variant}
        - data/shards/test/manifest.json
      params:
        - train.input_size
        - train.resize
        - predict
        - runtime.runs
        - runtime.warmup
        - variants.${item.variant}          # the variant timed (its depth head and codec)
        - runtime.device
        - runtime.precision
      outs:
        - results/runtime/${key}.json:
            cache: false
  evaluate:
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
        - results/predictions/${key}
        - data/curated/frames.parquet
        - data/curated/objects.parquet
        - data/curated/splits.csv
        - data/shards/${evaluate.split}/manifest.json   # the predicted frames (quarantined ones left out)
      params:
        - evaluate
        - variants
      metrics:
        - results/metrics/${key}.json:
            cache: false
      outs:
        - results/plots/${key}/evaluation.json:    # everything `aotdepth evaluate --json` prints
            cache: false
        - results/bootstrap/${key}.json:          # every flight resample's values (paired comparisons)
            cache: false
      plots:
        - results/plots/${key}/f1_comb.csv:
            template: pipeline/plot_templates/heatmap.json
            x: t_c
            y: t_iou
            title: F1_comb over (t_c, t_IoU)
            cache: false
        - results/plots/${key}/f1_comb.png:
            cache: false
        - results/plots/${key}/depth_error.csv:
            template: scatter
            x: range_m
            y: error_m
            title: depth error against true range (Fitness operating point)
            cache: false
        - results/plots/${key}/depth_error.png:
            cache: false
        - results/plots/${key}/depth_confusion.csv:
            template: confusion
            x: predicted
            y: actual
            title: depth-bin confusion (Fitness operating point)
            cache: false
  tables:
    cmd: >-
      python -m stages.tables --metrics results/metrics --bootstrap results/bootstrap --runtime results/runtime
      --curves results/curves --figures results/figures --datasheet results/datasheet.md
      --tables-out results/tables --per-range-out results/per_range --report-out results/REPORT.md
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
      - results/runtime
      - results/curves                  # the training curves' section of REPORT.md
      - bench/records/seeds.json        # tables.seeds_record: REPORT.md's seed variance
      - results/figures
      - results/datasheet.md
    params:
      - tables
      - download
      - variants                  # the rows, and which variants trained with the detector frozen
      - profile
      - train.trainable
      - train.seed                  # REPORT.md names the training seed
      - runtime.models              # table 02's rows (name -> variant, interpolation)
    outs:
      - results/tables:
          cache: false
      - results/REPORT.md:
          cache: false
      - results/per_range:
          cache: false
