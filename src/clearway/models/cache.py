"""Model cache, download (``fetch``), checksum check (``verify``) and ``resolve_model``.

* Cache folder: ``$CLEARWAY_CACHE`` or the platform user cache (``platformdirs``), sub-folder
  ``models``. Extra read-only folders to look in: ``$CLEARWAY_MODEL_PATH`` (``os.pathsep``
  separated), e.g. a folder of hand-copied weights on an offline device.
* ``fetch`` streams the URL (``http(s)://`` or ``file://``) into ``<name>.part`` in the cache
  folder with a tqdm progress bar, checks the sha256, then ``os.replace``-s it into place, so
  the final name only ever holds a complete, verified file; any failure removes the part file.
"""

from __future__ import annotations

import hashlib
import http.client
import os
import urllib.error
import urllib.request
from pathlib import Path

from ..errors import ModelError
from .registry import ModelEntry, get_entry

CHUNK = 1 << 16


def cache_dir() -> Path:
    """The models cache folder (not created here)."""
    root = os.environ.get("CLEARWAY_CACHE")
    if root:
        return Path(root).expanduser() / "models"
    import platformdirs

    return Path(platformdirs.user_cache_dir("clearway")) / "models"


def search_dirs() -> list[Path]:
    """Folders looked in for registry files: the cache, then ``$CLEARWAY_MODEL_PATH`` entries."""
    extra = [Path(p).expanduser() for p in os.environ.get("CLEARWAY_MODEL_PATH", "").split(os.pathsep) if p]
    return [cache_dir(), *extra]


def sha256_of(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def verify(path: str | Path, sha256: str | None = None) -> str:
    """Check ``path`` against ``sha256`` (or its registry entry, found by file name).

    Returns the file's sha256. Raises :class:`ModelError` on a mismatch, naming both hashes.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"cannot verify {path}: no such file")
    digest = sha256_of(path)
    if sha256 is None:
        from .registry import find_entry_by_filename

        entry = find_entry_by_filename(path.name)
        sha256 = entry.sha256 if entry else None
    if sha256 is not None and digest != sha256.lower():
        raise ModelError(f"checksum mismatch for {path}: sha256 is {digest}, expected {sha256.lower()}")
    return digest


def _offline_message(entry: ModelEntry, url: str, dest: Path, why: object) -> str:
    return (f"cannot download model '{entry.name}' from {url}: {why}. Without network access, download "
            f"{entry.filename} from {' or '.join(entry.urls) or url} on another machine and put it at {dest} "
            f"(or in a folder listed in CLEARWAY_MODEL_PATH)"
            + (f"; its sha256 must be {entry.sha256}" if entry.sha256 else ""))


def fetch(name: str | ModelEntry, url: str | None = None, dest_dir: str | Path | None = None,
          progress: bool = True, timeout: float = 30.0, force: bool = False) -> Path:
    """Download a registry model into the cache and verify it; returns the final path.

    Args:
        name: registry name or entry.
        url: override the entry's URL(s) (e.g. a ``file://`` mirror).
        dest_dir: target folder (default :func:`cache_dir`).
        progress: show a tqdm progress bar (on stderr).
        force: download even when a verified copy is already there.
    """
    entry = get_entry(name) if isinstance(name, str) else name
    dest_dir = Path(dest_dir) if dest_dir else cache_dir()
    dest = dest_dir / entry.filename
    if dest.is_file() and not force:
        try:
            verify(dest, entry.sha256)
            return dest
        except ModelError:
            pass  # corrupt copy: download again
    urls = [url] if url else list(entry.urls)
    if not urls:
        raise ModelError(f"model '{entry.name}' has no download URL; put {entry.filename} at {dest}")
    try:
        dest_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ModelError(f"cannot create the model cache folder {dest_dir}: {exc} (set CLEARWAY_CACHE)") from None
    errors = []
    for u in urls:
        try:
            return _download(u, dest, entry, progress, timeout)
        except ModelError:
            raise
        except (urllib.error.URLError, OSError, TimeoutError) as exc:
            errors.append((u, getattr(exc, "reason", exc)))
    u, why = errors[-1]
    raise ModelError(_offline_message(entry, u, dest, why))


def _download(url: str, dest: Path, entry: ModelEntry, progress: bool, timeout: float) -> Path:
    from tqdm import tqdm

    part = dest.with_name(dest.name + ".part")
    h = hashlib.sha256()
    try:
        with urllib.request.urlopen(url, timeout=timeout) as resp, open(part, "wb") as out:
            total = resp.headers.get("Content-Length")
            total = int(total) if total and total.isdigit() else entry.size
            with tqdm(total=total, unit="B", unit_scale=True, desc=entry.filename, disable=not progress,
                      leave=False) as bar:
                got = 0
                while True:
                    try:
                        chunk = resp.read(CHUNK)
                    except http.client.IncompleteRead as exc:
                        raise ModelError(f"download of '{entry.name}' from {url} was interrupted after "
                                         f"{got + len(exc.partial)} bytes; nothing was kept, run the fetch "
                                         "again") from None
                    if not chunk:
                        break
                    out.write(chunk)
                    h.update(chunk)
                    got += len(chunk)
                    bar.update(len(chunk))
            if total and got < total:
                raise ModelError(f"download of '{entry.name}' from {url} was interrupted: got {got} of {total} "
                                 f"bytes; nothing was kept, run the fetch again")
        digest = h.hexdigest()
        if entry.sha256 and digest != entry.sha256.lower():
            raise ModelError(f"checksum mismatch for '{entry.name}' downloaded from {url}: sha256 is {digest}, "
                             f"expected {entry.sha256}; the file was discarded")
        os.replace(part, dest)
        return dest
    finally:
        if part.exists():
            part.unlink()


def find_cached(entry: ModelEntry) -> Path | None:
    """First existing copy of the entry's file in :func:`search_dirs`."""
    for d in search_dirs():
        p = d / entry.filename
        if p.is_file():
            return p
    return None


def resolve_model(name_or_path: str | Path, verify_checksum: bool = True) -> Path:
    """A registry name or a path -> an existing model file.

    Paths are returned as they are (a missing path is an error). Registry names are looked up
    in the cache and ``CLEARWAY_MODEL_PATH``; nothing is downloaded here (use ``fetch`` or
    ``clearway models fetch NAME``), so the error says what to download and where to put it.
    """
    p = Path(str(name_or_path)).expanduser()
    if p.is_file():
        return p
    looks_like_path = p.suffix.lower() in (".onnx", ".tflite", ".pt") or os.sep in str(name_or_path)
    from .registry import REGISTRY

    if str(name_or_path) not in REGISTRY:
        if looks_like_path:
            raise ModelError(f"model file not found: {p}")
        get_entry(str(name_or_path))  # raises with the list of known names
    entry = REGISTRY[str(name_or_path)]
    found = find_cached(entry)
    if found is None:
        dest = cache_dir() / entry.filename
        raise ModelError(f"model '{entry.name}' is not downloaded: run `clearway models fetch {entry.name}` or "
                         f"download {entry.urls[0] if entry.urls else entry.filename} and put it at {dest} "
                         f"(or in a folder listed in CLEARWAY_MODEL_PATH)")
    if verify_checksum and entry.sha256:
        verify(found, entry.sha256)
    return found
