# The paper's findings checked against this run (pipeline/reporting/claims.py): REPORT.md checks every kind but
# runtime, RUNTIME.md the runtime kind; with the paper's own numbers (its tables 00_results,
# 01_results_interpolation and 02_performance, AOT test split).
#
# Subjects are variant names of params.yaml `variants`; `<variant>@<interpolation>` is that variant's depth
# re-decoded with a bin interpolation. `better`: higher | lower. Kinds and their verdicts (95 % paired
# flight-bootstrap intervals of the differences, the same resamples for every variant):
# - best: the best candidate (point estimate) against the best rival. holds: the difference favours it and is
#   distinguishable from 0; does not hold: it is distinguishably worse; undecided otherwise.
# - beats: every subject of `a` against every subject of `b`. holds: all pairs favour `a` distinguishably;
#   does not hold: one pair favours `b` distinguishably; undecided otherwise.
# - unchanged: each subject of `a` against `b` within +-tolerance. holds: every interval lies inside it;
#   does not hold: one lies wholly outside; undecided otherwise, and always when the detector was frozen.
# - runtime: mean inference_ms of the `a` rows (results/runtime/<name>.json) less the `b` row's, against
#   `paper_ms` +- `tolerance_ms`; only decided when measured as the paper (same device kind, precision, input).
#   Measured, so checked in results/RUNTIME.md (stage runtime_table), not in REPORT.md.
claims:
  - id: sigmoid_best_regression
    text: Sigmoid is the best regression encoding (lowest MALE)
    kind: best
    metric: male
    better: lower
    candidates: [sigmoid_sl1, sigmoid_mse]
    rivals: [direct_sl1, direct_mse, direct_berhu, inverse_sl1, inverse_mse, log_sl1, log_mse, relu_sl1, relu_mse]
    paper: {sigmoid_sl1: 28.9, sigmoid_mse: 32.4, relu_sl1: 33.3, log_sl1: 35.5}
  - id: soft_argmax_beats_ce
    text: Soft-Argmax losses beat cross-entropy (Fitness)
    kind: beats
    metric: fitness
    better: higher
    a: [cls_sa_sl1, cls_sa_mse]
    b: [cls_ce]
    paper: {cls_sa_sl1: 0.536, cls_sa_mse: 0.528, cls_ce: 0.509}
  - id: sa_sl1_best_fitness
    text: SA/SL1 has the best Fitness
    kind: best
    metric: fitness
    better: higher
    candidates: [cls_sa_sl1]
    rivals: [direct_sl1, direct_mse, direct_berhu, inverse_sl1, inverse_mse, log_sl1, log_mse, sigmoid_sl1,
             sigmoid_mse, relu_sl1, relu_mse, cls_ce, cls_sa_mse, ordinal]
    paper: {cls_sa_sl1: 0.536, cls_sa_mse: 0.528, ordinal: 0.527}
  - id: ordinal_beats_ce
    text: Ordinal regression beats cross-entropy classification (Fitness)
    kind: beats
    metric: fitness
    better: higher
    a: [ordinal]
    b: [cls_ce]
    paper: {ordinal: 0.527, cls_ce: 0.509}
  - id: interpolation_lowers_male
    text: Bin interpolation lowers the classification MALE (SA/SL1)
    kind: beats
    metric: male
    better: lower
    a: [cls_sa_sl1@equiangular, cls_sa_sl1@parabola, cls_sa_sl1@sinfit, cls_sa_sl1@maxfit, cls_sa_sl1@sinatanfit]
    b: [cls_sa_sl1]
    paper: {cls_sa_sl1: 37.9, cls_sa_sl1@equiangular: 31.1, cls_sa_sl1@parabola: 32.5, cls_sa_sl1@sinfit: 30.1,
            cls_sa_sl1@maxfit: 30.1, cls_sa_sl1@sinatanfit: 34.6}
  - id: sinfit_maxfit_best
    text: SinFit and MaxFit are the best bin interpolations
    kind: best
    metric: male
    better: lower
    candidates: [cls_sa_sl1@sinfit, cls_sa_sl1@maxfit]
    rivals: [cls_sa_sl1@equiangular, cls_sa_sl1@parabola, cls_sa_sl1@sinatanfit]
    paper: {cls_sa_sl1@sinfit: 30.1, cls_sa_sl1@maxfit: 30.1, cls_sa_sl1@equiangular: 31.1}
  - id: depth_head_costs_4ms
    text: A depth head costs about 4 ms of inference
    kind: runtime
    a: [sigmoid_sl1, cls_sa_sl1, ordinal]
    b: 2d_only
    paper_ms: 4.0              # 25.4-25.9 ms against 21.5 ms
    tolerance_ms: 1.5
    paper_conditions: {device: RTX 3090, precision: fp16, input_size: 2464}
    paper: {2d_only: 21.5, sigmoid_sl1: 25.9, cls_sa_sl1: 25.4, ordinal: 25.7}
  - id: depth_head_keeps_map
    text: The depth head barely changes 2D mAP
    kind: unchanged
    metric: map
    tolerance: 0.01            # +-1 percentage point of mAP
    a: [direct_sl1, direct_mse, direct_berhu, inverse_sl1, inverse_mse, log_sl1, log_mse, sigmoid_sl1,
        sigmoid_mse, relu_sl1, relu_mse, cls_ce, cls_sa_sl1, cls_sa_mse, ordinal]
    b: 2d_only
    paper: {2d_only: 0.277, cls_sa_sl1: 0.285, direct_berhu: 0.247}
