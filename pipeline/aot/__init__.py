"""The AOT dataset format as code: layout, names, classes, ground truth and valid encounters.

Facts follow ``shared/AOT.md`` (gathered from the official starter kit); see the modules for each.
"""

from pipeline.aot.classes import CLASSES, class_from_id
from pipeline.aot.layout import (
    BUCKET,
    GROUNDTRUTH_CSV,
    GROUNDTRUTH_JSON,
    PARTS,
    VALID_ENCOUNTERS_CSV,
    VALID_ENCOUNTERS_JSON,
    ImageName,
    image_key,
    image_name,
    imagesets_key,
    parse_image_key,
    parse_image_name,
    sample_key,
    validate_flight_id,
    validate_part,
)

__all__ = [
    "BUCKET", "CLASSES", "GROUNDTRUTH_CSV", "GROUNDTRUTH_JSON", "PARTS",
    "VALID_ENCOUNTERS_CSV", "VALID_ENCOUNTERS_JSON", "ImageName", "class_from_id", "image_key",
    "image_name", "imagesets_key", "parse_image_key", "parse_image_name", "sample_key",
    "validate_flight_id", "validate_part",
]
