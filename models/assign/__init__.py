"""Label assignment for the detector (SimOTA)."""
