"""Training: Ultralytics YOLO (``ultralytics_train``) and the open FOMO-style centroid model (``fomo``).

Both need the training stack (torch CPU, torchvision, ultralytics), installed by ``make train-env`` into
``.venv-train``; nothing here is imported by ``import clearway``.
"""
