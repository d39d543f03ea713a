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
