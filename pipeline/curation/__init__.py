"""Curation: ingest (ground truth -> tables), label rules with an audit trail, subsampling, splitting, audit."""
