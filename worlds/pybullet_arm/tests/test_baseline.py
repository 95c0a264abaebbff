"""`tools/worlds_baseline.py --quick` end to end: it produces the baseline table (a baseline: no
claim on which estimator is better)."""

import os
import re
import subprocess
import sys

from plan_source import REPO, forcefuse_binary

SCRIPT = os.path.join(REPO, "tools", "worlds_baseline.py")


def test_quick_baseline_prints_a_table_for_the_arm_and_the_default_scenario(tmp_path):
    out = subprocess.run(
        [sys.executable, SCRIPT, "--quick", "--out", str(tmp_path), "--forcefuse", forcefuse_binary()],
        # A guard against a hang only (≈ 20 s on 2 idle cores; a loaded machine took > 300 s).
        capture_output=True, text=True, timeout=3600,
    )
    assert out.returncode == 0, out.stderr
    lines = [l for l in out.stdout.splitlines() if l.startswith("|")]
    assert lines[0].startswith("| world | calibration | experiment | phase | observer | naive |")
    rows = [[c.strip() for c in l.strip("|").split("|")] for l in lines[2:]]
    assert all(len(r) == 9 for r in rows), out.stdout
    # two worlds × one experiment × three phases, every RMS a number
    assert len(rows) == 6, out.stdout
    assert [r[0] for r in rows[::3]] == ["`arm`", "`default scenario`"]
    assert [r[3] for r in rows] == ["free", "transition", "contact"] * 2
    number = re.compile(r"^\*?\*?\d+\.\d+\*?\*?$")
    for r in rows:
        assert all(number.match(c) for c in r[4:]), r
    # the calibration worked in both worlds, and its mass error is a number
    for r in rows[::3]:
        assert re.match(r"^mass [+-]\d+\.\d+ %$", r[1]), r
    # the intermediate files are kept with --out: the arm executed forcefuse's plan of its cell
    assert (tmp_path / "arm" / "plan_free-contact_x.csv").exists()
    assert (tmp_path / "arm" / "score_x.json").exists()
