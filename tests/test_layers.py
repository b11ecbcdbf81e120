"""The import graph of torchhmc/ against the layers declared in docs/architecture.md.

The table in the doc is the one statement of the layering: this test parses it, then
every ``import torchhmc.X`` / ``from torchhmc.X import ...`` in a module of package P
(top-level and inside functions alike) must name a package in a layer below P's.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "torchhmc"
DOC = ROOT / "docs" / "architecture.md"


def declared_layers() -> dict[str, int]:
    """{package or top-level module name: its layer, 0 at the bottom}, from the doc's table."""
    text = DOC.read_text()
    match = re.search(r"<!-- layers:[^>]*-->\s*```text\n(.*?)```", text, re.S)
    assert match, f"{DOC}: no '<!-- layers: ... -->' table"
    rows = [line.split() for line in match.group(1).splitlines() if line.strip()]
    return {name: level for level, row in enumerate(rows) for name in row}


def unit_of(path: Path) -> str:
    """The layer unit a source file belongs to: its package under torchhmc/, or its own stem."""
    relative = path.relative_to(PACKAGE)
    return relative.parts[0] if len(relative.parts) > 1 else relative.stem


def imported_units(path: Path) -> set[str]:
    """The torchhmc units a file imports (``torchhmc`` alone counts as ``__init__``)."""
    units: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "torchhmc":
                units.add(parts[1] if len(parts) > 1 else "__init__")
    return units


def sources() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if unit_of(p) != "conf")


def test_every_package_has_a_layer() -> None:
    layers = declared_layers()
    missing = sorted({unit_of(p) for p in sources()} - set(layers))
    assert not missing, f"docs/architecture.md's layer table lacks {missing}"


def test_no_import_against_the_layers() -> None:
    layers = declared_layers()
    wrong = [
        f"{p.relative_to(ROOT)} ({unit_of(p)}) imports {unit}"
        for p in sources()
        for unit in sorted(imported_units(p) - {unit_of(p)})
        if layers[unit] >= layers[unit_of(p)]
    ]
    assert not wrong, "imports against the layering:\n" + "\n".join(wrong)


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("from torchhmc.cues.likelihood import Likelihood\n", {"cues"}),
        ("def f():\n    import torchhmc.body.model as m\n", {"body"}),
        ("from torchhmc import __version__\n", {"__init__"}),
        ("from . import sibling\nimport numpy\n", set()),
    ],
)
def test_imports_are_read_where_they_stand(tmp_path: Path, source: str, expected: set[str]) -> None:
    """The reader sees imports inside functions (a lazy import counts) and skips relative ones."""
    path = tmp_path / "m.py"
    path.write_text(source)
    assert imported_units(path) == expected
