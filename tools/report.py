"""``python tools/report.py ...``: the same as ``python -m dea_mjx.report ...`` (see there)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from dea_mjx.report import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
