"""The paper's baselines in plain PyTorch: YOLOX-Tiny and its depth head variants."""
