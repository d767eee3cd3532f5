"""``clearway models``: list, inspect, fetch and verify models (registry + cache)."""

from __future__ import annotations

import json

import click

from .common import handle_errors


@click.group(name="models", help="List, inspect, fetch and verify models.")
def command() -> None:
    pass


@command.command(name="list", help="List registry entries and whether each is in the cache.")
@click.option("--json", "as_json", is_flag=True, help="print JSON")
@handle_errors
def list_cmd(as_json: bool) -> None:
    from ..models import ENTRIES
    from ..models.cache import cache_dir, find_cached

    rows = []
    for e in ENTRIES:
        found = find_cached(e)
        rows.append({"name": e.name, "family": e.family, "task": e.task, "file": e.filename,
                     "verified_sha256": bool(e.sha256), "licence": e.licence, "path": str(found) if found else None})
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    click.echo(f"cache: {cache_dir()}")
    for r in rows:
        mark = "cached" if r["path"] else "-"
        sha = "sha256" if r["verified_sha256"] else "no-sha"
        click.echo(f"{r['name']:<32} {r['family']:<12} {r['task']:<7} {sha:<7} {mark:<7} {r['licence']}")


@command.command(name="info", help="Show tensors, quantisation, parameters, size and MACs of a model.")
@click.argument("name_or_path")
@click.option("--json", "as_json", is_flag=True, help="print JSON")
@handle_errors
def info_cmd(name_or_path: str, as_json: bool) -> None:
    from ..models import REGISTRY, model_facts, resolve_model

    entry = REGISTRY.get(name_or_path)
    path = resolve_model(name_or_path)
    facts = model_facts(path)
    if as_json:
        d = facts.to_dict()
        if entry:
            d["entry"] = entry.to_dict()
        click.echo(json.dumps(d, indent=2, default=str))
        return
    if entry:
        click.echo(f"{entry.name}: {entry.family} {entry.task}, licence {entry.licence}; input {entry.input}")
    click.echo(facts.describe())


@command.command(name="fetch", help="Download a registry model into the cache and verify its checksum.")
@click.argument("name")
@click.option("--url", default=None, help="download from this URL instead (http(s):// or file://)")
@click.option("--force", is_flag=True, help="download even if a verified copy exists")
@click.option("--allow-unpinned", is_flag=True,
              help="download an entry without a pinned sha256 (it must still load as a model)")
@click.option("--max-mb", type=click.FloatRange(min=0, min_open=True), default=None,
              help="size cap of the download in MB (default: 5 %% above the known size, else 2 GiB)")
@handle_errors
def fetch_cmd(name: str, url: str | None, force: bool, allow_unpinned: bool, max_mb: float | None) -> None:
    from ..models import fetch, get_entry, sha256_of

    entry = get_entry(name)
    path = fetch(entry, url=url, force=force, allow_unpinned=allow_unpinned,
                 max_bytes=None if max_mb is None else int(max_mb * 1e6))
    if entry.sha256:
        click.echo(f"{path}")
    else:
        click.echo(f"{path}  (no pinned sha256: not verified; sha256 {sha256_of(path)} - pin it to verify it)")


@command.command(name="verify", help="Check a model file against its registry sha256 (or --sha256) and that it loads.")
@click.argument("path", type=click.Path(dir_okay=False))
@click.option("--sha256", "sha", default=None, help="expected sha256")
@handle_errors
def verify_cmd(path: str, sha: str | None) -> None:
    from pathlib import Path

    from ..models import verify
    from ..models.registry import find_entry_by_filename
    from ..runtime import open_session

    digest = verify(path, sha)
    open_session(path)  # a ModelError (exit 2) when the file is not a loadable model, whatever its checksum
    entry = find_entry_by_filename(Path(path).name)
    if sha or (entry is not None and entry.sha256):
        click.echo(f"OK {digest}  {path}")
    else:
        click.echo(f"{digest}  {path}  (no expected checksum known)")
