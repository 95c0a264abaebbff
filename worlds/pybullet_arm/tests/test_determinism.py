"""Same seed ⇒ identical log; another seed ⇒ other noise."""

import numpy as np

from helpers import phases_upto, run_plan
from plan_source import make_plan


def test_same_seed_same_log():
    plan, surfaces, _ = make_plan("free-contact", "y")
    short = phases_upto(plan, "settle_b")
    _, a, _ = run_plan(short, surfaces, seed=7)
    _, b, _ = run_plan(short, surfaces, seed=7)
    _, c, _ = run_plan(short, surfaces, seed=8)
    assert a.keys() == b.keys()
    for name in a:
        if name == "phase":
            assert a[name] == b[name]
        else:
            assert np.array_equal(a[name], b[name]), name
    assert not np.array_equal(a["fx"], c["fx"])
