# The paper's figures 1 and 2 (written by the histograms stage), rendered by `dvc plots show` as images.
plots:
  - results/figures/01_class_histograms.png
  - results/figures/02_depth_histograms.png
stages:
  download:
    cmd: python -m stages.download
    deps:
      - stages/download.py
      - pipeline/sources
      - pipeline/aot
    params:
      - download
    outs:
      - data/raw/manifest.parquet
  ingest:
    cmd: python -m stages.ingest
    deps:
      - stages/ingest.py
      - pipeline/aot
      - pipeline/curation/ingest.py
      - pipeline/curation/validate.py
      - pipeline/curation/columnar.py
      - pipeline/curation/downloaded.py
      - pipeline/curation/tables.py
      - data/raw/manifest.parquet   # stands for the ground truth and valid-encounters files
    params:
      - ingest
    outs:
      - data/interim/frames.parquet
      - data/interim/objects.parquet
      - data/interim/rejects.parquet
    metrics:
      - data/interim/ingest_metrics.json
  fix_labels:
    cmd: python -m stages.fix_labels
    deps:
      - stages/fix_labels.py
      - pipeline/curation/rules.py
      - pipeline/curation/tables.py
      - data/interim/frames.parquet
      - data/interim/objects.parquet
    params:
      - fix_labels
    outs:
      - data/interim/objects_fixed.parquet
      - data/curated/label_fixes.parquet
    metrics:
      - data/curated/fix_labels_metrics.json
  subsample:
    cmd: python -m stages.subsample
    deps:
      - stages/subsample.py
      - pipeline/curation/subsample.py
      - pipeline/curation/tables.py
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
    cmd: python -m stages.split
    deps:
      - stages/split.py
      - pipeline/curation/split.py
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
    cmd: python -m stages.shard
    deps:
      - stages/shard.py
      - pipeline/shards
      - data/curated/frames.parquet
      - data/curated/objects.parquet
      - data/curated/splits.csv
      - data/raw/manifest.parquet   # stands for the image files, which DVC never hashes
    params:
      - shard
    outs:
      - data/shards                 # per split: tar + Parquet shards and manifest.json
    metrics:
      - results/metrics/shard.json:
          cache: false
  histograms:
    cmd: python -m stages.histograms
    deps:
      - stages/histograms.py
      - pipeline/figures.py
      - pipeline/datasheet.py
      - pipeline/depthbins.py
      - data/shards/train/manifest.json   # the manifests change whenever a shard does
      - data/shards/val/manifest.json
      - data/shards/test/manifest.json
      - data/curated/splits.csv
      - data/curated/label_fixes.parquet
      - data/raw/manifest.parquet
    params:
      - download
      - shard
    outs:
      - results/figures
      - results/datasheet.md:
          cache: false
  train:
    foreach: ${variants}
    do:
      cmd: ${train.launcher} -m stages.train --variant ${key}
      deps:
        - stages/train.py
        - models
        - pipeline/params.py                # the strict reader of the train/predict/runtime sections
        - data/shards/train/manifest.json   # stands for the train shards
        - ${item.train_dep}                 # the init checkpoint folder of depth variants (2d_only: the manifest)
      params:
        - train
        - variants.${key}
      outs:
        - results/checkpoints/${key}:
            persist: true                   # an interrupted run resumes from last.pt
  predict:
    foreach: ${variants}
    do:
      cmd: python -m stages.predict --variant ${key}
      deps:
        - stages/predict.py
        - models
        - pipeline/params.py                # the strict reader of the train/predict/runtime sections
        - pipeline/predictions.py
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
      cmd: python -m stages.runtime --variant ${item.variant} --interpolation ${item.interpolation} --name ${key}
      deps:
        - stages/runtime.py
        - models
        - pipeline/params.py                # the strict reader of the train/predict/runtime sections
        - pipeline/interpolation.py
        - results/checkpoints/${item.variant}
        - data/shards/test/manifest.json
      params:
        - train.input_size
        - train.resize
        - predict
        - runtime.runs
        - runtime.warmup
        - runtime.device
        - runtime.precision
      outs:
        - results/runtime/${key}.json:
            cache: false
  evaluate:
    foreach: ${variants}
    do:
      cmd: python -m stages.evaluate --variant ${key}
      deps:
        - stages/evaluate.py
        - pipeline/metrics
        - pipeline/plots.py
        - pipeline/plot_templates
        - pipeline/interpolation.py
        - pipeline/depthbins.py
        - pipeline/predictions.py
        - results/predictions/${key}
        - data/curated/frames.parquet
        - data/curated/objects.parquet
        - data/curated/splits.csv
      params:
        - evaluate
        - variants.${key}.depth
      metrics:
        - results/metrics/${key}.json:
            cache: false
      outs:
        - results/plots/${key}/evaluation.json:    # everything `aotdepth evaluate --json` prints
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
    cmd: python -m stages.tables
    deps:
      - stages/tables.py
      - pipeline/tables.py
      - pipeline/report.py
      - results/metrics
      - results/runtime
      - results/figures
      - results/datasheet.md
    params:
      - tables
      - download
    outs:
      - results/tables:
          cache: false
      - results/REPORT.md:
          cache: false
