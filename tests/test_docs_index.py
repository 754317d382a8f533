"""docs/README.md indexes every decision note, and every note it links exists."""

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_every_note_is_indexed_and_every_link_exists():
    index = (DOCS / "README.md").read_text()
    linked = set(re.findall(r"\]\(([\w.-]+\.md)\)", index))
    notes = {p.name for p in DOCS.glob("*.md")} - {"README.md"}
    assert notes - linked == set(), f"notes missing from docs/README.md: {sorted(notes - linked)}"
    assert linked - notes == set(), f"docs/README.md links missing notes: {sorted(linked - notes)}"
