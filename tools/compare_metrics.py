#!/usr/bin/env python3
"""Compares two demo `metrics.json` files key by key, ignoring wall-clock timings and the
command line; exits 1 and lists the differences when a number moved.

    python3 tools/compare_metrics.py BEFORE/metrics.json AFTER/metrics.json

Used to check that a behaviour-preserving change leaves `forcefuse demo --seed 1` unchanged.
"""
import json
import sys

IGNORED = ('timing', 'command', 'computation', 'computation_s')


def strip(o):
    if isinstance(o, dict):
        return {k: strip(v) for k, v in o.items() if k not in IGNORED}
    if isinstance(o, list):
        return [strip(v) for v in o]
    return o


def walk(x, y, path, diffs):
    if type(x) is not type(y):
        diffs.append((path, x, y))
    elif isinstance(x, dict):
        for k in sorted(set(x) | set(y)):
            walk(x.get(k), y.get(k), f'{path}.{k}', diffs)
    elif isinstance(x, list):
        if len(x) != len(y):
            diffs.append((path, len(x), len(y)))
        else:
            for i, (p, q) in enumerate(zip(x, y)):
                walk(p, q, f'{path}[{i}]', diffs)
    elif x != y:
        diffs.append((path, x, y))


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    with open(sys.argv[1]) as a, open(sys.argv[2]) as b:
        before, after = strip(json.load(a)), strip(json.load(b))
    diffs = []
    walk(before, after, '', diffs)
    for d in diffs[:40]:
        print('DIFF', *d)
    print('identical' if not diffs else f'{len(diffs)} differences')
    sys.exit(1 if diffs else 0)


if __name__ == '__main__':
    main()
