"""Model registry, cache, download and model facts.

``resolve_model(name_or_path)`` turns a registry name or a path into a local file;
``fetch(name)`` downloads and verifies; ``model_facts(path)`` describes a model file.
"""

from .cache import cache_dir, fetch, resolve_model, search_dirs, sha256_of, verify
from .labels import embedded_metadata, embedded_names, load_labels, read_labels, shipped_labels
from .registry import ENTRIES, REGISTRY, ModelEntry, get_entry

__all__ = ["ENTRIES", "REGISTRY", "ModelEntry", "cache_dir", "embedded_metadata", "embedded_names", "fetch",
           "get_entry", "load_labels", "model_facts", "read_labels", "resolve_model", "search_dirs", "sha256_of",
           "shipped_labels", "verify"]


def model_facts(path):
    """See :func:`clearway.models.facts.model_facts`."""
    from .facts import model_facts as _facts

    return _facts(path)
