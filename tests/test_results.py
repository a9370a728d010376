"""The committed results: readable as they are, from any clone."""

import re
from pathlib import Path

from dea_mjx.bench.hlo import read

ROOT = Path(__file__).resolve().parent.parent
ABSOLUTE = re.compile(r"(?<![\w.])/(?:tmp|root|home|work|Users|private|var/folders)/")


def test_committed_results_name_no_folder_of_a_machine():
    # A run records where it wrote; a study cell is repointed relative to the repository, and
    # the cache by its setting. A folder of the machine it ran on means neither was done.
    text = {".json", ".jsonl", ".yaml", ".md", ".csv", ".log", ".txt"}
    files = [p for p in (ROOT / "docs").rglob("*")
             if p.suffix in text or (p.suffix == ".gz" and Path(p.stem).suffix in text)]
    assert files
    offenders = [str(p.relative_to(ROOT)) for p in files if ABSOLUTE.search(read(p, errors="replace"))]
    assert offenders == []


LINK = re.compile(r"\]\(([^)\s]+)\)")


def slug(heading: str) -> str:
    """A heading's anchor as GitHub makes it: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_every_link_of_the_docs_lands_on_a_file_and_a_heading():
    """The README and docs/ link into each other by section: a renamed heading or a moved file
    breaks a reader's path silently, so each relative link's file exists and its anchor is one
    of that file's headings."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    broken = []
    for page in pages:
        for target in LINK.findall(page.read_text()):
            if re.match(r"[a-z]+://", target):
                continue
            path, _, anchor = target.partition("#")
            file = (page.parent / path).resolve() if path else page
            if not file.exists():
                broken.append(f"{page.name}: {target} (no such file)")
            elif anchor and file.suffix == ".md":
                headings = {slug(line.lstrip("#")) for line in file.read_text().splitlines() if line.startswith("#")}
                if anchor not in headings:
                    broken.append(f"{page.name}: {target} (no such heading)")
    assert broken == []
