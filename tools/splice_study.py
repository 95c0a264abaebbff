"""Splices the tables printed by `cargo run --release --example observer_study` into
docs/observer.md (run from the repository root):

    cargo run --release --example observer_study > /tmp/study.md
    python3 tools/splice_study.py /tmp/study.md
"""
import sys

study = open(sys.argv[1]).read()


def section(title):
    a = study.index(title)
    a = study.index("\n", a) + 1
    nxt = study.find("\n## ", a)
    return study[a : nxt if nxt >= 0 else len(study)].strip()


def between(s, start, end, new):
    a = s.index(start) + len(start)
    b = s.index(end, a) if end else len(s)
    return s[:a] + "\n\n" + new + ("\n\n" + s[b:] if end else "\n")


path = "docs/observer.md"
s = open(path).read()
s = between(s, "the comparison is of the two Riccati designs alone) is measured by `observer_study`:",
            "The continuous design lags by one sample", section("## Continuous versus discrete design"))
s = between(s, "same experiment logs (x axis, default scenario), errors per SPEC §9:",
            "At true rest the coupling does not matter", section("## Sensitivity to the contact coupling"))
s = between(s, "**Design choices taken out one at a time** (x experiment, same log):", "## 7.",
            section("## Design choices, one at a time"))
s = between(s, "free motion and over steady contact):", None, section("## Results against the baselines"))
open(path, "w").write(s)
