# Planted label defects with a known truth (pipeline/sources/synthetic/defects.py): the suspects queue measured on
# them (bench/bench_suspects.py, docs/REVIEW.md "Measured on planted defects"). Deep-merged onto params.yaml
# (pipeline/core/profiles.py). Every kind and rate is an ASSUMPTION (AOT's own are unmeasured, docs/AOT.md): set high
# enough that each kind reaches the curated 2 Hz set a few dozen times in the default's 84 flights. A frame-level
# rate applies at 10 Hz, so about a fifth of those defects survive subsample.
download:
  synthetic:
    defects:
      seed: 0
      range_track_scale: 0.15      # per ranged track (a planned object without a glitch run)
      range_track_offset: 0.15
      range_stretch: 0.25
      class_track: 0.15            # per track of a confusable class (Bird / Flock / Airborne, Airplane / Helicopter)
      id_switch: 0.5               # per flight with two tracks labelled together on >= 10 frames
      range_frame: 0.02            # per ranged object-frame
      class_frame: 0.03           # per object-frame of a confusable class
      box_shift: 0.025             # per object-frame with a real (not placeholder) box
      box_scale: 0.025
      box_placeholder: 0.06        # per object-frame whose box is 48 px or more
      overlooked: 0.025            # per object-frame
      spurious: 0.02              # per frame
# The model checks on every split: val predictions besides test's, and train's out of sample (cross-fitting).
predict:
  splits: [val, test]
suspects:
  crossfit_folds: 2
