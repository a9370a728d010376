"""``python -m dea_mjx.bench.hlo FILE.hlo.txt[.gz] ...``: the kernels of one update, by kind, in
programs the benchmark kept (``python -m dea_mjx.bench --modes launches --hlo DIR``), so that
what a GPU launched can be read on a machine without one."""

from __future__ import annotations

import argparse
import gzip
import json
from pathlib import Path

from dea_mjx.bench.kernels import body_kernels


def read(path: Path, errors: str = "strict") -> str:
    """A text file's contents, gunzipped where its name ends in ``.gz``."""
    with (gzip.open(path, "rt", errors=errors) if path.suffix == ".gz" else open(path, errors=errors)) as fp:
        return fp.read()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dea_mjx.bench.hlo",
                                     description="the kernels of one update, by kind, in kept programs")
    parser.add_argument("files", nargs="+", type=Path)
    args = parser.parse_args(argv)
    for path in args.files:
        if not path.is_file():
            parser.error(f"{path}: no such file")
        print(json.dumps({"file": path.name, **body_kernels(read(path))}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
