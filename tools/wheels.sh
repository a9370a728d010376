#!/usr/bin/env bash
# Makes the wheel folders tools/offline_run.sh installs on a GPU machine without a package
# index (Python 3.12, x86_64, JAX with CUDA, flax, optax, orbax, numpy, scipy already there).
# Left out to save room: what neither MJX nor the project imports (MuJoCo's viewer apps,
# flask, mediapy), and dm_control's locomotion, dog and test assets (the suite tasks we run
# do not load them). About 40 MB in all. Usage, from the project root: bash tools/wheels.sh
set -euo pipefail
cd "$(dirname "$0")/.."
pick=(--no-deps --only-binary=:all: --python-version 3.12 --implementation cp -q
      --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_24_x86_64
      --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64)
py=${PYTHON:-python3}
mkdir -p .whl .whld .whlg
$py -m pip download "${pick[@]}" -d .whl brax==0.14.2 mujoco==4.0.1 mujoco-core==4.0.1 \
  mujoco-mjx==3.17.0 playground==0.2.0 dm-env==1.6 dm-tree==0.1.10 glfw==2.11.1 jaxopt==0.8.5 \
  trimesh==5.2.4 ml-collections==1.1.0 tensorboardx==2.6.5 omegaconf==2.4.0 rich==15.0.0 \
  markdown-it-py==4.3.0 mdurl==0.1.2 pygments==2.21.0
$py -m pip download "${pick[@]}" -d .whld lxml==6.2.1 pyopengl==3.1.10
$py -m pip download "${pick[@]}" -d .whlg gymnasium==1.4.0 farama-notifications==0.0.6 cloudpickle==3.1.3
full=$(mktemp -d)
$py -m pip download "${pick[@]}" -d "$full" dm-control==1.0.52
$py - "$full"/dm_control-1.0.52-py3-none-any.whl .whld/dm_control-1.0.52-py3-none-any.whl <<'PY'
"""Copies dm_control's wheel without the assets the suite tasks never load (RECORD kept true)."""
import sys
import zipfile

DROP = ("dm_control/locomotion/soccer/", "dm_control/locomotion/walkers/assets",
        "dm_control/locomotion/arenas/assets", "dm_control/suite/dog_assets/",
        "dm_control/mujoco/testing/", "dm_control/mjcf/test_assets/", "dm_control/blender/",
        "dm_control/suite/all_domains.png", "dm_control/locomotion/walls.png",
        "dm_control/locomotion/gaps.png")
source, target = (zipfile.ZipFile(sys.argv[1]), zipfile.ZipFile(sys.argv[2], "w", zipfile.ZIP_DEFLATED))
kept, record = set(), None
for info in source.infolist():
    if info.filename.startswith(DROP):
        continue
    if info.filename.endswith(".dist-info/RECORD"):
        record = info
        continue
    target.writestr(info, source.read(info))
    kept.add(info.filename)
lines = [line for line in source.read(record).decode().splitlines()
         if line.split(",")[0] in kept or line.split(",")[0] == record.filename]
target.writestr(record, "\n".join(lines) + "\n")
target.close()
PY
rm -rf "$full"
du -sh .whl .whld .whlg
