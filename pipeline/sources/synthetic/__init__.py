"""The synthetic AOT source: a deterministic generator of a complete AOT tree (the embedded default data).

``generate(out, seed=..., parts=..., flights=..., seconds=...)`` writes ``<part>/ImageSets/groundtruth.json``,
the valid-encounters file derived by the official rule, the frames ``<part>/Images/<flight>/<ts><flight>.png``
and ``manifest.parquet``. Modules: camera (pinhole geometry), shapes (class silhouettes), raster (silhouette ->
alpha patch and tight box), trajectory (smooth paths), scene (flights, objects, label quirks), labels
(entities), defects (planted label defects and their truth), backdrop and render (images), generate (the tree),
cli (``aotdepth synth``).
"""

from pipeline.sources.synthetic.generate import generate

__all__ = ["generate"]
