"""The README and the notebooks point only at files inside the repository, and the README stays
short enough for a newcomer."""

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
PATH = re.compile(r"`((?:docs|benchmarks|notebooks|jaxhand|tests)/[\w./-]+)`")


def _documents() -> list[tuple[Path, str]]:
    docs = [(p, p.read_text()) for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]]
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(nb.read_text())["cells"]
        text = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
        docs.append((nb, text))
    return docs


def _inside(target: Path) -> bool:
    try:
        target.resolve().relative_to(ROOT)
    except ValueError:
        return False
    return True


@pytest.mark.parametrize(("path", "text"), _documents(), ids=lambda x: getattr(x, "name", ""))
def test_every_link_resolves_inside_the_repository(path, text):
    bad = []
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue  # a web address or an anchor in the same page
        file = (path.parent / target.split("#")[0]).resolve()
        if not (_inside(file) and file.exists()):
            bad.append(target)
    for named in PATH.findall(text):  # a file named in code quotes, from the repository root
        name = named.rstrip(".")
        if "*" not in name and "<" not in name and not (ROOT / name).exists():
            bad.append(name)
    assert not bad, f"{path.relative_to(ROOT)} points at what the repository lacks: {bad}"
    assert "../shared" not in text and "/work/" not in text


def test_the_readme_is_short_and_starts_with_the_two_commands():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 120
    head = "\n".join(lines[:15])
    assert "jaxhand demo" in head and "pytest" in head
