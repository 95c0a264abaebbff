#!/usr/bin/env python3
"""Lists functions in src/ longer than a limit (default 120 lines), counted from the `fn` line to
its closing brace at the same indentation: python3 tools/long_functions.py [LIMIT]."""
import glob
import re
import sys

limit = int(sys.argv[1]) if len(sys.argv) > 1 else 120
found = 0
for path in sorted(glob.glob('src/**/*.rs', recursive=True)):
    lines = open(path, encoding='utf-8').read().split('\n')
    for i, line in enumerate(lines):
        m = re.match(r'^(\s*)(pub(\([^)]*\))? )?(const )?(unsafe )?fn (\w+)', line)
        if not m or line.rstrip().endswith(';'):
            continue
        indent = m.group(1)
        for j in range(i + 1, len(lines)):
            if lines[j].startswith(indent + '}'):
                break
        n = j - i + 1
        if n > limit:
            found += 1
            print(f'{path}:{i + 1}: {m.group(6)} has {n} lines')
print(f'{found} functions longer than {limit} lines')
sys.exit(1 if found else 0)
