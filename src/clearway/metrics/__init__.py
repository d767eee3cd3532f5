"""Evaluation metrics, one module per concept (pure functions on numpy arrays).

``grid`` and ``navigation`` (evalbench), ``detection`` (detect), ``depth`` (depth) and
``stereo`` (stereo). Import the submodule you need; nothing heavy is imported here.
"""
