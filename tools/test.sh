#!/usr/bin/env bash
# The whole test suite: the Rust tests, then the Python suites (the Python package and the
# PyBullet arm world). The Python parts need their packages installed first:
#
#   pip install ./python ./worlds/pybullet_arm pytest
#
# (.ci/run does that on a fresh machine). Set FORCEFUSE_SKIP_PYTHON=1 to run the Rust tests only.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --release
if [ "${FORCEFUSE_SKIP_PYTHON:-0}" != "0" ]; then
  echo "FORCEFUSE_SKIP_PYTHON set: Python suites skipped"
  exit 0
fi
python=${PYTHON:-python3}
missing=()
for module in pytest numpy pybullet forcefuse forcefuse_arm; do
  "$python" -c "import $module" 2>/dev/null || missing+=("$module")
done
if ((${#missing[@]})); then
  echo "Python modules missing: ${missing[*]}" >&2
  echo "install them with: pip install ./python ./worlds/pybullet_arm pytest" >&2
  exit 1
fi
# One pytest run per suite: each has its own conftest.py.
"$python" -m pytest -q python/tests
"$python" -m pytest -q worlds/pybullet_arm/tests
