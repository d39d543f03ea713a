"""The training engine, split as YOLOX splits its trainer: config, the loop, EMA, LR schedule and optimizer groups,
device and precision, distributed helpers and the data loader each in a module of its own."""
