"""The per-sample path allocates nothing on the Rust side: with a malloc-counting shim preloaded,
update and propagate make no malloc/realloc call (Python's own small objects come from its
arenas), while building an observer does."""

import pathlib
import shutil
import subprocess
import sys

import pytest

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parents[1]

PROBE = """
import ctypes, numpy as np, forcefuse
count = ctypes.CDLL(None).malloc_count
count.restype = ctypes.c_ulong
cal = forcefuse.Calibration.load({calibration!r})
obs = cal.observer()
p = np.array([0.8, 0.0, 0.6]); q = np.array([0.0, 1.0, 0.0, 0.0])
f = np.array([5.0, -3.0, -119.5]); a = np.full((2, 3), 2.5)
lists = ([0.8, 0.0, 0.6], [0.0, 1.0, 0.0, 0.0], [5.0, -3.0, -119.5], [[2.5] * 3] * 2)
for _ in range(1000):
    obs.update(0.0, p, q, f, a); obs.propagate(p)
n = 20000
before = count()
for k in range(n):
    out = obs.update(k * 0.004, p, q, f, a)
    obs.propagate(p)
arrays = (count() - before) / n
before = count()
for k in range(n):
    out = obs.update(k * 0.004, *lists)
    obs.propagate(lists[0])
as_lists = (count() - before) / n
before = count()
for _ in range(100):
    cal.observer()
build = (count() - before) / 100
print(arrays, as_lists, build)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="LD_PRELOAD shim: Linux only")
def test_update_and_propagate_do_not_allocate(tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler for the malloc-counting shim")
    shim = tmp_path / "libmalloc_count.so"
    subprocess.run(
        [cc, "-shared", "-fPIC", "-O2", "-o", shim, HERE / "malloc_count.c", "-ldl"], check=True
    )
    calibration = str(REPO / "examples" / "data" / "calibration.toml")
    done = subprocess.run(
        [sys.executable, "-c", PROBE.format(calibration=calibration)],
        env={"LD_PRELOAD": str(shim), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        check=True,
    )
    arrays, as_lists, build = map(float, done.stdout.split())
    # One Rust allocation per call would count 1 per sample.
    assert arrays < 0.01, f"{arrays} malloc calls per update+propagate with NumPy arrays"
    assert as_lists < 0.01, f"{as_lists} malloc calls per update+propagate with lists"
    assert build >= 1.0, "the shim counts nothing: the probe proves nothing"
