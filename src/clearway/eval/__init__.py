"""Evaluation against ground truth: dataset readers (``labels``), runners per kind (``runners``)
and Markdown reports with plots (``report``). Used by ``clearway eval``."""
