"""Bench-only stand-in for ``torchvision`` (see bench/reference_shims/README.md): just the ``ops`` that the
reference YOLOX imports. Never on sys.path outside bench.bench_reference."""

from . import ops

__version__ = "0.0+aotdepth.bench.shim"
SHIM = True  # how bench_reference (and its test) tell the stand-in from a real torchvision

__all__ = ["ops"]
