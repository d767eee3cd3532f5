"""Helpers shared by the tests, imported as ``support.*`` (``tests/`` is on pytest's ``pythonpath``).

* :mod:`support.paths`: the repository, the shared fixtures and sample images (skip, or fail under CI).
* :mod:`support.fake_stages`: fake pipeline stages, sources and readers with known behaviour.
* :mod:`support.media`: small files built on the fly (videos, constant-output ONNX models).
* :mod:`support.bridges`, :mod:`support.stereo_synth`: bridge results and readers, synthetic stereo pairs.
* :mod:`support.web_driver`: the Chromium driver script that ``e2e/test_web_browser.py`` runs.
"""
