"""Fixtures: simulated logs and the CLI's outputs, made once per session by the `forcefuse`
binary of this repository (`target/release/forcefuse`, built here if needed; or $FORCEFUSE_BIN)."""

import csv
import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


def _binary():
    given = os.environ.get("FORCEFUSE_BIN")
    if given:
        return pathlib.Path(given)
    # A no-op when the binary is current (CI's `cargo test --release` has built it).
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=REPO, check=True)
    return REPO / "target" / "release" / "forcefuse"


@pytest.fixture(scope="session")
def cli():
    binary = _binary()

    def run(*args):
        done = subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"forcefuse {' '.join(map(str, args))}: {done.stderr}")

    return run


@pytest.fixture(scope="session")
def data(cli, tmp_path_factory):
    """Paths of a calibration log, its CLI calibration, an experiment-free log and the CLI's
    `observe` output on it."""
    d = tmp_path_factory.mktemp("forcefuse")
    paths = {
        "cal_log": d / "cal.csv",
        "cal_toml": d / "calibration.toml",
        "cal_report": d / "calibration_report.md",
        "log": d / "free_contact_x.csv",
        "est": d / "est.csv",
        "dir": d,
    }
    cli("simulate", "--program", "calibration", "--seed", 3, "-o", paths["cal_log"])
    cli("calibrate", paths["cal_log"], "-o", paths["cal_toml"], "--report", paths["cal_report"])
    cli("simulate", "--program", "free-contact", "--axis", "x", "--seed", 4, "-o", paths["log"])
    cli("observe", "--calibration", paths["cal_toml"], paths["log"], "-o", paths["est"])
    return paths


def read_csv(path):
    """A CSV file as a dict of columns (lists of str)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return {name: [r[i] for r in body] for i, name in enumerate(header)}
