"""Model cache, download (``fetch``), checksum check (``verify``) and ``resolve_model``.

* Cache folder: ``$CLEARWAY_CACHE`` or the platform user cache (``platformdirs``), sub-folder
  ``models``. Extra read-only folders to look in: ``$CLEARWAY_MODEL_PATH`` (``os.pathsep``
  separated), e.g. a folder of hand-copied weights on an offline device.
* ``fetch`` streams the URL (``http(s)://`` or ``file://``) into ``<stem>.part<suffix>`` in the cache
  folder with a tqdm progress bar, checks the sha256, then ``os.replace``-s it into place, so
  the final name only ever holds a complete, verified file; any failure removes the part file.
* An entry without a pinned sha256 is refused unless the caller opts in
  (``allow_unpinned=True``, ``clearway models fetch NAME --allow-unpinned``); an opted-in
  download must still load as a model (ONNX / TF Lite parse: a silently truncated body
  does not) and its sha256 is printed so that it can be pinned.
* Every download has a size cap: ``max_bytes``, else 5 % (+ 64 KiB) above the entry's known
  size, else :data:`DEFAULT_MAX_BYTES` (``$CLEARWAY_MAX_DOWNLOAD_MB`` overrides it). A
  ``Content-Length`` above the cap is refused before reading; a body that grows past it is
  cut off and discarded. A pinned size must match exactly.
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
#: the cap of a download whose size is not known (the largest registry model is ~100 MB)
DEFAULT_MAX_BYTES = 2 << 30


def download_cap(entry: ModelEntry, max_bytes: int | None = None) -> int:
    """The size cap in bytes of a download of ``entry`` (see the module doc)."""
    if max_bytes is not None:
        return int(max_bytes)
    if entry.size:
        return int(entry.size * 1.05) + (64 << 10)
    env = os.environ.get("CLEARWAY_MAX_DOWNLOAD_MB")
    if env:
        try:
            return int(float(env) * 1e6)
        except ValueError:
            raise ModelError(f"$CLEARWAY_MAX_DOWNLOAD_MB must be a number of megabytes, got {env!r}") from None
    return DEFAULT_MAX_BYTES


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
          progress: bool = True, timeout: float = 30.0, force: bool = False, allow_unpinned: bool = False,
          max_bytes: int | None = None) -> Path:
    """Download a registry model into the cache and verify it; returns the final path.

    Args:
        name: registry name or entry.
        url: override the entry's URL(s) (e.g. a ``file://`` mirror).
        dest_dir: target folder (default :func:`cache_dir`).
        progress: show a tqdm progress bar (on stderr).
        force: download even when a verified copy is already there.
        allow_unpinned: download an entry that has no pinned sha256 (it must still load as a model).
        max_bytes: size cap in bytes (default :func:`download_cap`).
    """
    entry = get_entry(name) if isinstance(name, str) else name
    if not entry.sha256 and not allow_unpinned:
        raise ModelError(f"model '{entry.name}' has no pinned sha256, so its download cannot be verified; to "
                         f"download it anyway run `clearway models fetch {entry.name} --allow-unpinned` "
                         "(fetch(..., allow_unpinned=True)) and pin the sha256 it prints")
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
            return _download(u, dest, entry, progress, timeout, download_cap(entry, max_bytes))
        except ModelError:
            raise
        except (urllib.error.URLError, OSError, TimeoutError) as exc:
            errors.append((u, getattr(exc, "reason", exc)))
    u, why = errors[-1]
    raise ModelError(_offline_message(entry, u, dest, why))


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


def _check_loads(path: Path, entry: ModelEntry, url: str) -> None:
    """An unpinned download must parse as a model (catches a body truncated without Content-Length)."""
    import zipfile

    from ..runtime import open_session

    try:
        if path.suffix == ".pt":  # a PyTorch checkpoint is a zip archive: its directory and CRCs must check
            with zipfile.ZipFile(path) as zf:
                bad = zf.testzip()
            if bad is not None:
                raise ModelError(f"member {bad} fails its CRC")
        else:
            open_session(path)
    except Exception as exc:
        raise ModelError(f"download of '{entry.name}' from {url} does not load as a model ({exc}); it is not "
                         "pinned by a sha256, so it was discarded (truncated or not a model)") from None


def _download(url: str, dest: Path, entry: ModelEntry, progress: bool, timeout: float, cap: int) -> Path:
    from tqdm import tqdm

    part = dest.with_name(f"{dest.stem}.part{dest.suffix}")  # keeps the suffix: the load check needs it
    h = hashlib.sha256()
    try:
        with urllib.request.urlopen(url, timeout=timeout) as resp, open(part, "wb") as out:
            total = resp.headers.get("Content-Length")
            if total and total.isdigit() and int(total) > cap:
                raise ModelError(f"download of '{entry.name}' from {url} is {_mb(int(total))}, more than the "
                                 f"{_mb(cap)} cap; nothing was downloaded")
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
                    if got + len(chunk) > cap:
                        raise ModelError(f"download of '{entry.name}' from {url} sent more than {_mb(cap)} "
                                         "(its size cap); it was cut off and discarded")
                    out.write(chunk)
                    h.update(chunk)
                    got += len(chunk)
                    bar.update(len(chunk))
            if total and got < total:
                raise ModelError(f"download of '{entry.name}' from {url} was interrupted: got {got} of {total} "
                                 f"bytes; nothing was kept, run the fetch again")
        if entry.size and got != entry.size and entry.sha256:
            raise ModelError(f"download of '{entry.name}' from {url} is {got} bytes, expected {entry.size}; "
                             "nothing was kept")
        digest = h.hexdigest()
        if not entry.sha256:
            _check_loads(part, entry, url)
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
