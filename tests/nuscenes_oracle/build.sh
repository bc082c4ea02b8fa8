#!/usr/bin/env bash
# The devkit oracle for tests/llmrg_data/test_nuscenes_oracle.py: nuscenes-devkit 1.2.0 in its own small
# environment (it pins numpy < 2), run on the project's synthetic nuScenes.
#   bash tests/nuscenes_oracle/build.sh [MAIN_PYTHON]   # MAIN_PYTHON: where llmrg_data is installed
# Writes .cache/nuscenes-oracle.json (the tests read it, or $LLMRG_NUSCENES_ORACLE); the venv
# stays in .cache/nuscenes-oracle-venv (or $LLMRG_ORACLE_VENV) and is reused when present.
set -euo pipefail
cd "$(dirname "$0")/../.."
main_python="${1:-python}"
venv="${LLMRG_ORACLE_VENV:-.cache/nuscenes-oracle-venv}"
out="${LLMRG_NUSCENES_ORACLE:-.cache/nuscenes-oracle.json}"
if ! "$venv/bin/python" -c "import nuscenes.nuscenes" >/dev/null 2>&1; then
  python3 -m venv "$venv"
  # The devkit without its declared dependencies, then only what the modules it loads import
  # (nuscenes.nuscenes imports cv2, matplotlib, sklearn; the export script shapely). Not needed:
  # descartes, fire, parameterized, pycocotools (rendering, scripts' CLIs, its own tests).
  "$venv/bin/python" -m pip install --quiet --no-deps nuscenes-devkit==1.2.0
  "$venv/bin/python" -m pip install --quiet "numpy<2" pyquaternion "shapely~=2.0.3" \
    "opencv-python-headless<4.12" "matplotlib>=3.6" scikit-learn Pillow tqdm cachetools
fi
fixture="$(mktemp -d)"
trap 'rm -rf "$fixture"' EXIT
"$main_python" -m llmrg_data.loaders.nuscenes_synthetic "$fixture/nusc"
"$venv/bin/python" tests/nuscenes_oracle/compute.py "$fixture/nusc" "$out"
