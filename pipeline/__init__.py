"""Curation library for long-range object-level depth data over the AOT dataset (importable without torch)."""

__version__ = "0.1.0"
