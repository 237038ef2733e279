"""The docs keep up with the code: fidelity tags resolve, every config key has its row.

Fidelity tags. The code cites the papers' items as the word FIDELITY followed by one or more ids:
`3.4`, `G9`, `E1`, a section `8`, a whole section `2.x`, a range `4.4-4.8` or `G1-G7`, and lists
joined by `,` or `/` (`3.2, 3.4, 9.4`); a letter id may also follow after a space (`6.1 G1-G7`).
A comment may wrap between the word and its ids (a `#` on the next line). Rule: every id must be
the first word of a heading of docs/fidelity.md (a trailing `.` dropped, so `## 8. Sanity tests`
is section 8); `N.x` needs the section heading N; a range within one section or letter
(`4.4-4.8`, `G1-G7`) needs every id from one end to the other, and any other range both ends.

Config rows. docs/configuration.md has one table row per key of `RunConfig`, walked with
`dataclasses.fields` (nested sections as `section.key`): `| `key` | `default` | meaning |`.
The default cell is a TOML value; parsed, it must equal the dataclass default with the same type
(tuples compare as TOML arrays), so `1.0` for a float and `1` for an int.
"""

from __future__ import annotations

import dataclasses
import importlib
import re
import sys
from pathlib import Path

import pytest

from muzero.config import RunConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
FIDELITY_DOC = ROOT / "docs" / "fidelity.md"
CONFIG_DOC = ROOT / "docs" / "configuration.md"
SCANNED = ("muzero", "games", "tests", "scripts", "configs")

_ID = r"(?:[A-Z]\d+|\d+(?:\.(?:\d+|x))?)"
_ITEM = rf"{_ID}(?:[-\u2013]{_ID})?"
_SEP = r"(?:[\s#]*[,/][\s#]*|[\s#]+(?=[A-Z]\d))"
_TAG = re.compile(rf"FIDELITY[\s#]+({_ITEM}(?:{_SEP}{_ITEM})*)")


def _expand(item: str) -> list[str]:
    """One id or range as the ids it stands for: 4.4-4.6 -> 4.4, 4.5, 4.6; 2.x -> 2."""
    ends = re.split(r"[-\u2013]", item)
    if len(ends) == 1:
        return [item[:-2] if item.endswith(".x") else item]
    lo, hi = ends
    for form, sep in ((r"(\d+)\.(\d+)", "."), (r"([A-Z])(\d+)", "")):
        a, b = re.fullmatch(form, lo), re.fullmatch(form, hi)
        if a and b and a.group(1) == b.group(1) and int(a.group(2)) <= int(b.group(2)):
            return [f"{a.group(1)}{sep}{n}" for n in range(int(a.group(2)), int(b.group(2)) + 1)]
    return [lo, hi]


def tag_ids(text: str) -> list[tuple[int, str]]:
    """(line, id) for every id of every fidelity tag in `text`, ranges expanded."""
    found = []
    for match in _TAG.finditer(text):
        line = text.count("\n", 0, match.start()) + 1
        for item in re.split(_SEP, match.group(1)):
            found += [(line, i) for i in _expand(item)]
    return found


def heading_ids(markdown: str) -> list[str]:
    """The first word of each heading of `markdown`, a trailing '.' dropped."""
    return [m.rstrip(".") for m in re.findall(r"^#{2,6} +(\S+)", markdown, re.MULTILINE)]


def unresolved(sources: dict[str, str], headings: set[str]) -> list[str]:
    """'file:line: FIDELITY id' for each cited id that is not a heading."""
    return [
        f"{name}:{line}: FIDELITY {i}"
        for name, text in sorted(sources.items())
        for line, i in tag_ids(text)
        if i not in headings
    ]


def scanned_sources() -> dict[str, str]:
    """The text of every source, config and doc file under the scanned folders."""
    sources = {}
    for folder in SCANNED:
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix in (".py", ".toml", ".md", ".sh") and "__pycache__" not in path.parts:
                sources[str(path.relative_to(ROOT))] = path.read_text(encoding="utf-8")
    return sources


def test_tag_parsing_golden():
    text = (
        "x (FIDELITY 4.4-4.6, 8.5) and FIDELITY 6.1 G1-G3; FIDELITY E1; EZ: 1024\n"
        "# cut at FIDELITY\n#   4.12), FIDELITY 3.4 / 9.4, FIDELITY 2.x, FIDELITY 8) "
        "FIDELITY.md FIDELITY item FIDELITY 1.9-2.1"
    )
    assert tag_ids(text) == [
        (1, "4.4"), (1, "4.5"), (1, "4.6"), (1, "8.5"),
        (1, "6.1"), (1, "G1"), (1, "G2"), (1, "G3"),
        (1, "E1"),
        (2, "4.12"), (3, "3.4"), (3, "9.4"), (3, "2"), (3, "8"), (3, "1.9"), (3, "2.1"),
    ]  # fmt: skip
    assert heading_ids("# Title\n## 8. Sanity tests\n### 3.4 Min-max\n#### G9 Value\n") == [
        "8", "3.4", "G9",
    ]  # fmt: skip
    sources = {"a.py": "ok (FIDELITY 3.4)\n\nbad (FIDELITY 3.4-3.6)"}
    assert unresolved(sources, {"3.4", "3.6"}) == ["a.py:3: FIDELITY 3.5"]


def test_every_fidelity_tag_resolves_to_a_heading():
    headings = heading_ids(FIDELITY_DOC.read_text(encoding="utf-8"))
    missing = unresolved(scanned_sources(), set(headings))
    assert not missing, "tags with no heading in docs/fidelity.md:\n" + "\n".join(missing)
    assert len(tag_ids("\n".join(scanned_sources().values()))) > 50  # the scan sees the tags


def test_fidelity_headings_are_unique():
    headings = [h for h in heading_ids(FIDELITY_DOC.read_text(encoding="utf-8")) if h[0].isdigit()]
    doubles = sorted({h for h in headings if headings.count(h) > 1})
    assert not doubles, f"headings used twice in docs/fidelity.md: {doubles}"


def test_atari_config_items_resolve():
    from tests.test_atari_config import FIDELITY as ATARI_ITEMS

    headings = set(heading_ids(FIDELITY_DOC.read_text(encoding="utf-8")))
    assert sorted({item for _, _, item in ATARI_ITEMS} - headings) == []


def _defines(path: Path, name: str) -> bool:
    pattern = rf"^\s*(?:async\s+)?(?:def|class)\s+{re.escape(name)}\b|^{re.escape(name)}\s*[:=]"
    return re.search(pattern, path.read_text(encoding="utf-8"), re.MULTILINE) is not None


DOCS = (ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")))
_PATH_REF = re.compile(r"`((?:muzero|games|tests|scripts|configs)/[\w/.-]+?)(?:::(\w+))?`")
# Dotted references to modules and their members; `muzero.Game` (a schema name) is not one.
_MODULE_REF = re.compile(r"`((?:muzero|games)\.[a-z_]\w*(?:\.\w+)*)`")


def missing_paths(markdown: str) -> list[str]:
    """The `dir/file.py` and `file.py::name` references of `markdown` that are not there."""
    missing = []
    for rel, name in _PATH_REF.findall(markdown):
        path = ROOT / rel.rstrip("/")
        if not path.exists():
            missing.append(rel)
        elif name and not _defines(path, name):
            missing.append(f"{rel}::{name}")
    return missing


def missing_modules(markdown: str) -> list[str]:
    """The `muzero.module.member` references of `markdown` that do not import or resolve."""
    missing = []
    for dotted in _MODULE_REF.findall(markdown):
        parts = dotted.split(".")
        for split in range(len(parts), 0, -1):
            try:
                found: object = importlib.import_module(".".join(parts[:split]))
            except ImportError:
                continue
            for attribute in parts[split:]:
                found = getattr(found, attribute, None)
            break
        else:
            found = None
        if found is None:
            missing.append(dotted)
    return missing


def test_reference_checks_golden():
    text = "`muzero/cli.py` `muzero/nowhere.py` `muzero/cli.py::main` `muzero/cli.py::nope`"
    assert missing_paths(text) == ["muzero/nowhere.py", "muzero/cli.py::nope"]
    text = "`muzero.cli.main` `muzero.cli.nope` `muzero.nowhere` `muzero.Game`"
    assert missing_modules(text) == ["muzero.cli.nope", "muzero.nowhere"]


def test_fidelity_doc_cites_many_places():
    assert len(_PATH_REF.findall(FIDELITY_DOC.read_text(encoding="utf-8"))) > 50


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_docs_cite_files_names_and_modules_that_exist(doc):
    text = doc.read_text(encoding="utf-8")
    missing = missing_paths(text) + missing_modules(text)
    assert not missing, f"{doc.name} cites what is not there:\n" + "\n".join(missing)


# --- docs/configuration.md ------------------------------------------------------------------------


def config_defaults(cls: type = RunConfig, prefix: str = "") -> dict[str, object]:
    """Every key of the config schema as 'section.key' -> its default, tuples as lists."""

    def plain(v: object) -> object:
        return [plain(x) for x in v] if isinstance(v, tuple) else v

    out: dict[str, object] = {}
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if dataclasses.is_dataclass(default):
            out.update(config_defaults(type(default), f"{prefix}{f.name}."))
        else:
            out[prefix + f.name] = plain(default)
    return out


def config_rows(markdown: str) -> list[tuple[str, str]]:
    """(key, default cell) of every table row whose first two cells are `code`."""
    return re.findall(r"^\| `([\w.]+)` \| `([^`]*)` \|", markdown, re.MULTILINE)


def _same(a: object, b: object) -> bool:
    """Equal and of the same types throughout (True is not 1, 1 is not 1.0)."""
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def test_config_rows_parse_golden():
    doc = "| key | default |\n|---|---|\n| `a.b` | `1.0` | x |\n| `c` | `[1, 2]` | y |\n"
    assert config_rows(doc) == [("a.b", "1.0"), ("c", "[1, 2]")]
    assert _same(1.0, 1.0) and not _same(1, 1.0) and not _same(True, 1)
    assert _same([1, [2.0]], [1, [2.0]]) and not _same([1], [1, 2])
    assert config_defaults()["network.downsample_blocks"] == [2, 3, 3]


def test_configuration_doc_has_one_row_per_key_with_its_default():
    rows = config_rows(CONFIG_DOC.read_text(encoding="utf-8"))
    defaults = config_defaults()
    keys = [k for k, _ in rows]
    missing = sorted(set(defaults) - set(keys))
    assert not missing, f"keys without a row in docs/configuration.md: {missing}"
    unknown = sorted(set(keys) - set(defaults))
    assert not unknown, f"rows in docs/configuration.md for keys that do not exist: {unknown}"
    doubles = sorted({k for k in keys if keys.count(k) > 1})
    assert not doubles, f"keys with two rows in docs/configuration.md: {doubles}"
    wrong = []
    for key, cell in rows:
        try:
            written = tomllib.loads(f"v = {cell}")["v"]
        except tomllib.TOMLDecodeError:
            written = f"<not TOML: {cell}>"
        if not _same(written, defaults[key]):
            wrong.append(f"{key}: the doc says {cell}, the code {defaults[key]!r}")
    assert not wrong, "defaults that differ:\n" + "\n".join(wrong)


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_docs_hold_current_facts_only(doc):
    text = doc.read_text(encoding="utf-8")
    assert not re.search(r"\bsessions?\b", text, re.IGNORECASE)
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b", text)  # no dates
