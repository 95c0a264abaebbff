"""Median time of one `Observer.update` from Python with NumPy arrays (and of the whole
per-sample loop: update, reading `force_tool`, propagate).

    python bench_update.py [calibration.toml]

Without an argument it uses the repository's `examples/data/calibration.toml`.
"""

import pathlib
import platform
import statistics
import sys
import time

import numpy as np

import forcefuse

REPO = pathlib.Path(__file__).resolve().parents[1]


def median_ns(fn, batch=1000, batches=200):
    """Median over `batches` of the mean time of one call in a batch of `batch` calls, ns."""
    times = []
    for _ in range(batches):
        start = time.perf_counter_ns()
        for _ in range(batch):
            fn()
        times.append((time.perf_counter_ns() - start) / batch)
    return statistics.median(times)


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else REPO / "examples" / "data" / "calibration.toml"
    cal = forcefuse.Calibration.load(path)
    obs = cal.observer()
    d = cal.to_dict()
    # The tool at rest in pose B (tool z down), touching nothing, with the calibrated sensor
    # noise: 1024 samples cycled (the observer checks every channel for repeated readings, so
    # one sample fed again and again would be a stuck sensor).
    rng = np.random.default_rng(0)
    position = np.array([0.8, 0.0, 0.6])
    orientation = np.array([0.0, 1.0, 0.0, 0.0])
    specific_force = np.array([0.0, 0.0, -9.81])
    samples = []
    for k in range(1024):
        force = (
            specific_force * cal.mass_kg
            + cal.force_bias_n
            + rng.normal(size=3) * np.array(d["force_noise_std_n"])
        )
        volts = np.array(
            [
                np.array(a["offset_v"])
                + np.array(a["sensitivity_v_per_mps2"]) * specific_force
                + rng.normal(size=3) * np.array(a["noise_std_v"])
                for a in d["accelerometer"]
            ]
        )
        samples.append((k * cal.sample_period_s, force, volts))
    state = {"k": 0}

    def next_sample():
        k = state["k"] = (state["k"] + 1) & 1023
        return samples[k]

    def update():
        t, force, volts = next_sample()
        obs.update(t, position, orientation, force, volts)

    def loop():
        t, force, volts = next_sample()
        out = obs.update(t, position, orientation, force, volts)
        out.force_tool
        obs.propagate(position)

    def propagate():
        obs.propagate(position)

    for _ in range(10000):  # warm up
        loop()
    print(f"machine: {platform.machine()}, {platform.processor() or 'unknown cpu'}, "
          f"Python {platform.python_version()}, NumPy {np.__version__}")
    print(f"update (NumPy arrays):                median {median_ns(update):8.0f} ns")
    print(f"propagate:                            median {median_ns(propagate):8.0f} ns")
    print(f"update + force_tool + propagate:      median {median_ns(loop):8.0f} ns")
    print(f"picking the next sample (included above): median {median_ns(next_sample):8.0f} ns")
    lists = [(t, f.tolist(), v.tolist()) for t, f, v in samples]

    position_list, orientation_list = position.tolist(), orientation.tolist()

    def update_lists():
        k = state["k"] = (state["k"] + 1) & 1023
        t, force, volts = lists[k]
        obs.update(t, position_list, orientation_list, force, volts)

    print(f"update (lists):                       median {median_ns(update_lists):8.0f} ns")

if __name__ == "__main__":
    main()
