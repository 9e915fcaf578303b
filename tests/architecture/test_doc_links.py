"""README and docs say what is true: every file they link or name exists."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "examples").rglob("README.md"))]
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
# a backticked repository path: starts with a top-level folder of the repository
TOP = ("src/", "config/", "docs/", "tests/", "examples/", "scripts/", ".ci/", "launch/")
CODE = re.compile(r"`([^`\s]+)`")


def references(md: Path):
    text = md.read_text()
    for m in LINK.finditer(text):
        target = m.group(1)
        if not re.match(r"^[a-z]+:", target):
            yield target, (md.parent / target)
    for m in CODE.finditer(text):
        p = m.group(1).rstrip(".,:;").split("::")[0]
        if p.startswith(TOP) and not any(c in p for c in "*<>{}[]|$=") and not p.endswith("/..."):
            yield p, ROOT / p


@pytest.mark.parametrize("md", DOCS, ids=[str(p.relative_to(ROOT)) for p in DOCS])
def test_every_file_a_document_names_exists(md):
    missing = sorted({ref for ref, path in references(md) if not path.exists()})
    assert not missing, f"{md.relative_to(ROOT)} names files that do not exist: {missing}"


def test_the_link_check_can_fail(tmp_path):
    f = tmp_path / "x.md"
    f.write_text("see [a](nothing_here.md) and `config/no/such.yaml` but not [b](https://example.org)\n")
    assert [r for r, p in references(f) if not p.exists()] == ["nothing_here.md", "config/no/such.yaml"]
