#!/usr/bin/env python3
"""The baseline table of the worlds (issue 10, item 4; docs/worlds.md): today's calibration and
observer against naive, naive-fused and the low-pass, in every world.

    python3 tools/worlds_baseline.py [--quick] [--out DIR [--reuse]] [--forcefuse BIN] [--scenarios DIR]

Worlds: the PyBullet arm (worlds/pybullet_arm) with arm-only gravity compensation and with the
payload in the servo's gravity model; `scenarios/paper_cell.toml` and every `scenarios/keys/*.toml`
(skipped if absent); the default scenario for reference. In each: the calibration program on the
world (the arm executes the plan `forcefuse plan` exports for its cell), `forcefuse calibrate` on
that log (its failure text if it fails), the four free-contact experiments (position controlled,
open loop: x, y, z, oblique), `forcefuse observe` and `forcefuse score` on each. Prints a
Markdown table on stdout: world, calibration (relative mass error, or the error), experiment,
phase, and the RMS error on the experiment's axis of interest (SPEC §9, N) of the observer,
naive, naive-fused, low-pass, and observer / naive-fused. Progress goes to stderr.

`--reuse` with `--out`: keep the logs and calibrations a previous run left in DIR (same seeds, so
the same files) and only rerun `observe` and `score` where they exist: the table of a changed
observer in seconds instead of the arm's minutes.

`--quick` (CI): the arm with arm-only gravity compensation and the default scenario, one
experiment (x). Seeds: calibration 1, experiments 2. Needs target/release/forcefuse (built with
cargo if missing) and, for the arm, `pip install ./worlds/pybullet_arm`; the arm package of this
checkout is used (PYTHONPATH), not an installed copy.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import glob
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import tomllib

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
ARM_DIR = os.path.join(REPO, "worlds", "pybullet_arm")
APPROACHES = ["x", "y", "z", "oblique"]
ESTIMATORS = ["observer", "naive", "naive_fused", "lowpass"]
PHASES = ["free", "transition", "contact"]
CAL_SEED, RUN_SEED = "1", "2"


REUSE = False  # --reuse: keep logs and calibrations already in --out


def reused(path: str) -> bool:
    """Whether `path` is kept from a previous run (`--reuse`)."""
    return REUSE and os.path.exists(path)


class StepError(RuntimeError):
    """A command of the pipeline failed; the message is its error text."""


def run(cmd: list[str], env: dict | None = None) -> str:
    """Runs `cmd`; its stdout, or StepError with the last `error:` line of its stderr."""
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        lines = [l for l in out.stderr.strip().splitlines() if l.strip()]
        errors = [l for l in lines if l.startswith("error")]
        raise StepError(clean((errors or lines or [f"exit {out.returncode}"])[-1]))
    return out.stdout


def clean(message: str) -> str:
    """An error line for the table: without `error: ` and the file the command was working on
    (`calibrating from PATH: `, `scoring PATH: `), each part of the error chain shown once."""
    message = re.sub(r"^(\w+ from |\w+ )?/\S+: ", "", message.removeprefix("error: "))
    parts: list[str] = []
    for part in message.split(": "):
        if part not in parts:
            parts.append(part)
    return ": ".join(parts)


class World:
    """One world: how to make its calibration log and its free-contact logs, and its true mass."""

    def __init__(self, name: str, directory: str, forcefuse: str):
        self.name, self.dir, self.ff = name, directory, forcefuse
        os.makedirs(directory, exist_ok=True)

    def path(self, name: str) -> str:
        return os.path.join(self.dir, name)


class ArmWorld(World):
    """The PyBullet arm; `payload` puts the tool in the servo's gravity model."""

    def __init__(self, name, directory, forcefuse, payload: bool):
        super().__init__(name, directory, forcefuse)
        self.payload = payload
        self.env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [ARM_DIR] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
        # (in a subprocess: importing pybullet prints to stdout, where the table goes)
        mass = run([sys.executable, "-c", "from forcefuse_arm.config import load_config; "
                    "print(load_config()['tool']['mass_kg'])"], env=self.env)
        self.true_mass = float(mass.split()[-1])

    def arm(self, *args: str) -> str:
        return run([sys.executable, "-m", "forcefuse_arm", *args], env=self.env)

    def log(self, program: str, axis: str | None, seed: str) -> str:
        name = program if axis is None else f"{program}_{axis}"
        cell, plan, log = (self.path(f"{k}_{name}.{e}") for k, e in
                           (("cell", "toml"), ("plan", "csv"), ("log", "csv")))
        if reused(log):
            return log
        approach = [] if axis is None else ["--axis", axis]
        self.arm("cell", "--program", program, *approach, "-o", cell, "--forcefuse", self.ff, "--force")
        run([self.ff, "plan", "--program", program, *approach, "--cell", cell, "-o", plan, "--force"])
        payload = ["--payload-in-gravity-model"] if self.payload else []
        self.arm("run", plan, "--cell", cell, "-o", log, "--seed", seed, "--force", *payload)
        return log


class SimWorld(World):
    """forcefuse's simulator on `scenario` (None: the embedded default)."""

    def __init__(self, name, directory, forcefuse, scenario: str | None):
        super().__init__(name, directory, forcefuse)
        self.scenario = [] if scenario is None else ["--scenario", scenario]
        text = open(scenario).read() if scenario else run([forcefuse, "scenario", "--print-default"])
        mass = tomllib.loads(text).get("tool", {}).get("mass_kg")
        if mass is None:  # a partial scenario file: the default's
            mass = tomllib.loads(run([forcefuse, "scenario", "--print-default"]))["tool"]["mass_kg"]
        self.true_mass = float(mass)

    def log(self, program: str, axis: str | None, seed: str) -> str:
        name = program if axis is None else f"{program}_{axis}"
        log = self.path(f"log_{name}.csv")
        if reused(log):
            return log
        approach = [] if axis is None else ["--axis", axis]
        run([self.ff, "simulate", *self.scenario, "--program", program, *approach,
             "-o", log, "--seed", seed, "--force"])
        return log


def calibrate(world: World) -> tuple[str | None, str]:
    """(calibration file or None, the table's calibration cell: mass error or the failure)."""
    try:
        log = world.log("calibration", None, CAL_SEED)
    except StepError as e:
        return None, f"calibration run fails: {e}"
    cal = world.path("cal.toml")
    try:
        if not reused(cal):
            run([world.ff, "calibrate", log, "-o", cal, "--force"])
    except StepError as e:
        return None, f"fails: {e}"
    with open(cal, "rb") as f:
        mass = float(tomllib.load(f)["mass_kg"])
    return cal, f"mass {100 * (mass - world.true_mass) / world.true_mass:+.3f} %"


def experiment(world: World, cal: str | None, axis: str) -> dict | str:
    """The RMS per estimator and phase of one free-contact experiment, or the failure text."""
    try:
        log = world.log("free-contact", axis, RUN_SEED)
        if cal is None:
            return "not scored (no calibration)"
        est, score = world.path(f"est_{axis}.csv"), world.path(f"score_{axis}.json")
        run([world.ff, "observe", "--calibration", cal, log, "-o", est, "--force"])
        run([world.ff, "score", log, est, "--approach", axis, "--json", score, "--force"])
    except StepError as e:
        return f"fails: {e}"
    with open(score) as f:
        report = json.load(f)
    out = {}
    for s in report["estimators"]:
        m = s["metrics"]
        ax = m["axis"]
        out[s["name"]] = {p: (m[p]["rms_n"][ax] if m.get(p) else None) for p in PHASES}
    return out


def baseline(world: World, approaches: list[str]) -> dict:
    """Calibration and experiments of one world."""
    t0 = time.time()
    cal, cal_text = calibrate(world)
    runs = {a: experiment(world, cal, a) for a in approaches}
    print(f"{world.name}: {cal_text}; {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    return {"world": world.name, "calibration": cal_text, "experiments": runs}


def fmt(v) -> str:
    return "—" if v is None else f"{v:.3f}"


def table(results: list[dict]) -> str:
    """The Markdown table of `baseline` results, failures as numbered notes below it."""
    notes: list[str] = []

    def note(text: str) -> str:
        if text.startswith("fails: ") or text.startswith("calibration run fails: "):
            kind, _, why = text.partition(": ")
            if why not in notes:
                notes.append(why)
            return f"{kind} [{notes.index(why) + 1}]"
        return text

    head = ["world", "calibration", "experiment", "phase", "observer", "naive", "naive-fused",
            "low-pass", "observer / naive-fused"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * 3 + "---|" + "--:|" * 5]
    for r in results:
        first = True
        for axis, exp in r["experiments"].items():
            lead = [f"`{r['world']}`", note(r["calibration"])] if first else ["", ""]
            first = False
            if isinstance(exp, str):
                lines.append("| " + " | ".join(lead + [axis, note(exp)] + [""] * 5) + " |")
                continue
            for i, phase in enumerate(PHASES):
                vals = [exp.get(e, {}).get(phase) for e in ESTIMATORS]
                obs, fused = vals[0], vals[2]
                ratio = None if obs is None or not fused else obs / fused
                cells = (lead if i == 0 else ["", ""]) + [axis if i == 0 else "", phase]
                lines.append("| " + " | ".join(cells + [fmt(v) for v in vals]
                                              + ([f"**{ratio:.2f}**" if ratio > 1 else f"{ratio:.2f}"]
                                                 if ratio is not None else ["—"])) + " |")
                lead = ["", ""]
    lines += [""] + [f"[{i}] {text}" + "  " * (i < len(notes)) for i, text in enumerate(notes, 1)]
    return "\n".join(lines).rstrip() + "\n"


def worlds(args, out: str) -> list[World]:
    ff = args.forcefuse
    found = [ArmWorld("arm", os.path.join(out, "arm"), ff, payload=False)]
    if not args.quick:
        found.append(ArmWorld("arm, payload in gravity model", os.path.join(out, "arm_payload"), ff, True))
        scen = args.scenarios
        files = [os.path.join(scen, "paper_cell.toml")] + sorted(glob.glob(os.path.join(scen, "keys", "*.toml")))
        for path in files:
            if os.path.exists(path):
                name = os.path.relpath(path, os.path.dirname(scen))
                found.append(SimWorld(name, os.path.join(out, name.replace("/", "_")), ff, path))
    found.append(SimWorld("default scenario", os.path.join(out, "default"), ff, None))
    return found


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="two worlds, one experiment (for CI)")
    ap.add_argument("--out", help="keep every log, plan, calibration and score here (default: a temporary directory)")
    ap.add_argument("--reuse", action="store_true",
                    help="with --out: keep the logs and calibrations already there, rerun observe and score")
    ap.add_argument("--forcefuse", default=os.path.join(REPO, "target", "release", "forcefuse"))
    ap.add_argument("--scenarios", default=os.path.join(REPO, "scenarios"),
                    help="where paper_cell.toml and keys/*.toml are (default: the repo's scenarios/)")
    ap.add_argument("--jobs", type=int, default=2, help="worlds run in parallel (default 2)")
    args = ap.parse_args(argv)
    global REUSE
    REUSE = args.reuse and args.out is not None
    if not os.path.exists(args.forcefuse):
        subprocess.run(["cargo", "build", "--release"], cwd=REPO, check=True)
    approaches = ["x"] if args.quick else APPROACHES
    with tempfile.TemporaryDirectory(prefix="worlds_baseline_") as tmp:
        out = os.path.abspath(args.out or tmp)
        found = worlds(args, out)
        with concurrent.futures.ThreadPoolExecutor(max(args.jobs, 1)) as pool:
            results = list(pool.map(lambda w: baseline(w, approaches), found))
    print(table(results), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
