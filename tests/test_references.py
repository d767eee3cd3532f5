"""Every citation of a specification document ("seed NNN" + locator) refers to an entry of
docs/references.md, uses the one documented form, and (where ../shared/seeds is present) names a
section, table, figure, algorithm or equation that exists in that document."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from support.paths import REPO, fixtures_root

SCANNED = ("src", "docs", "tests")
SUFFIXES = {".py", ".md", ".toml", ".h", ".txt", ".yaml"}
#: ``seed NNN`` and what follows it on the line
CITE = re.compile(r"\b[Ss]eeds?\s+(\d{3})\b(?:'s)?([^\n]*)")
#: the documented locators, right after the key (optionally after an opening parenthesis)
LOCATOR = re.compile(r"^\s*\(?(§|Table |Fig\. |Alg\. |eq\. )([0-9IVX]+(?:[.\-][0-9A-Za-z]+)*)")
#: words that start a locator: after a key they must be one of the documented forms
LOCATOR_WORD = re.compile(r"^\s*\(?(§|Tables?\b|Fig(?:ure|s?\.?)|Alg(?:orithm|\.)|[Ee]qs?\.|[Ee]quation"
                          r"|[Ss]ec(?:tion|\.))")
#: other spellings of a key: seed003, seed-3, seed #3, "seed 3 §..." (a random seed such as "seed 0" is no citation)
BAD_KEY = re.compile(r"(?<![\[\"#/])\bseed[-_]?0\d\d\b|\b[Ss]eeds?\s*#\s*\d"
                     r"|\b[Ss]eeds?\s+\d{1,2}\b(?=\s*\(?(?:§|Table|Fig|Alg|eq\.))"
                     r"|\b[Ss]eed(?:'s)?\s+\(?(?=§|Table\b|Fig\.|Alg\.|eq\.)")


def _files() -> list[Path]:
    out = [REPO / "README.md", REPO / "ARCHITECTURE.md"]
    for top in SCANNED:
        out += [p for p in sorted((REPO / top).rglob("*")) if p.is_file() and p.suffix in SUFFIXES]
    return [p for p in out if p.name != "test_references.py"]


def citations() -> list[tuple[str, str, str | None, str | None]]:
    """``(where, key, locator kind, locator)`` of every citation in the scanned files."""
    out = []
    for path in _files():
        for lineno, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            for m in CITE.finditer(line):
                loc = LOCATOR.match(m.group(2))
                where = f"{path.relative_to(REPO)}:{lineno}"
                out.append((where, f"seed{m.group(1)}", loc and loc.group(1).strip(), loc and loc.group(2)))
    return out


def _keys() -> set[str]:
    return set(re.findall(r"`\[(seed\d{3})\]`", (REPO / "docs" / "references.md").read_text(encoding="utf-8")))


def test_every_cited_key_has_an_entry():
    keys = _keys()
    assert keys == {f"seed{i:03d}" for i in range(5)}
    cites = citations()
    assert len(cites) > 50  # the scan finds the citations
    assert [c for c in cites if c[1] not in keys] == []


def test_one_citation_form():
    bad = []
    for path in _files():
        for lineno, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            bad += [f"{path.relative_to(REPO)}:{lineno}: {m.group(0)!r}" for m in BAD_KEY.finditer(line)]
            for m in CITE.finditer(line):
                if LOCATOR_WORD.match(m.group(2)) and not LOCATOR.match(m.group(2)):
                    bad.append(f"{path.relative_to(REPO)}:{lineno}: {m.group(0)[:40]!r}")
    assert bad == []


def _seed_text(key: str) -> str:
    folder = fixtures_root() / "seeds"
    files = sorted(folder.glob(f"{key[4:]}_*.txt")) if folder.is_dir() else []
    if not files:
        pytest.skip(f"specification documents not found in {folder}")
    return files[0].read_text(encoding="utf-8", errors="replace")


def _section_exists(text: str, section: str) -> bool:
    roman = re.fullmatch(r"([IVX]+)(?:-([A-Z]))?", section)
    if roman:
        parts = re.split(r"(?m)^\s*([IVX]+)\.\s+[A-Z]", text)
        for i in range(1, len(parts) - 1, 2):
            if parts[i] == roman.group(1):
                sub = roman.group(2)
                return sub is None or re.search(rf"(?m)^\s*{sub}\.\s+[A-Z]", parts[i + 1]) is not None
        return False
    return all(re.search(rf"(?m)^\s*(?:\*\*)?{re.escape(s)}\.?\s+[A-Z0-9]", text) for s in section.split("-"))


def locator_exists(text: str, kind: str, locator: str) -> bool:
    """Whether ``kind`` (``§``, ``Table``, ``Fig.``, ``Alg.``, ``eq.``) ``locator`` is in the document ``text``."""
    if kind == "§":
        return _section_exists(text, locator)
    if kind == "Table":
        return all(re.search(rf"(?i)\btable\s+{re.escape(t)}\b", text) for t in locator.split("-"))
    if kind == "Fig.":
        return re.search(rf"(?i)\bfig(?:ure|\.)?\s*{re.escape(locator.rstrip('abcdef'))}\b", text) is not None
    if kind == "Alg.":
        return re.search(rf"(?i)\balgorithm\s+{re.escape(locator)}\b", text) is not None
    if kind == "eq.":
        return all(re.search(rf"\({re.escape(e)}\)|\\tag\{{{re.escape(e)}\}}", text) for e in locator.split("-"))
    raise AssertionError(kind)


def test_locators_exist_in_the_documents():
    missing = []
    for where, key, kind, loc in citations():
        if kind is not None and key in _keys() and not locator_exists(_seed_text(key), kind, loc):
            missing.append(f"{where}: {key} {kind}{'' if kind == '§' else ' '}{loc}")
    assert missing == []


def test_locator_check_can_fail():
    text = "III. PROPOSED METHODOLOGY\nB. Model Architecture\nIV. VALIDATION\nTABLE I\n(4.1)\n3.2 Setup\n"
    assert locator_exists(text, "§", "III-B") and not locator_exists(text, "§", "IV-B")
    assert locator_exists(text, "Table", "I") and not locator_exists(text, "Table", "II")
    assert locator_exists(text, "eq.", "4.1") and not locator_exists(text, "eq.", "4.1-4.3")
    assert locator_exists(text, "§", "3.2") and not locator_exists(text, "§", "3.3")
