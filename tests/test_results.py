"""The committed results: readable as they are, from any clone."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ABSOLUTE = re.compile(r"(?<![\w.])/(?:tmp|root|home|work|Users|private|var/folders)/")


def test_committed_results_name_no_folder_of_a_machine():
    # A run records where it wrote; a study cell is repointed relative to the repository, and
    # the cache by its setting. A folder of the machine it ran on means neither was done.
    files = [p for p in (ROOT / "docs").rglob("*") if p.suffix in {".json", ".jsonl", ".yaml", ".md", ".csv", ".log"}]
    assert files
    offenders = [str(p.relative_to(ROOT)) for p in files if ABSOLUTE.search(p.read_text(errors="replace"))]
    assert offenders == []
