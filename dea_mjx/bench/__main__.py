"""``python -m dea_mjx.bench``: the benchmark's command line (see ``dea_mjx/bench/__init__.py``)."""

from dea_mjx.bench import main

raise SystemExit(main())
