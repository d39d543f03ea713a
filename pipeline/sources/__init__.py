"""Data sources for the download stage: ``synthetic`` (the embedded default), ``s3`` and ``local``."""
