"""The training engine, split as YOLOX splits its trainer: config, the loop (``fit``: the epochs), its state
(resume and save), the resume identity, EMA, LR schedule and optimizer groups, distributed helpers and the data
loader each in a module of its own. Device and precision live in models.device, which prediction shares."""
