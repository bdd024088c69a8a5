#!/usr/bin/env python3
"""compare_outputs.py BEFORE AFTER (two folders of scripts/shipped_outputs.sh): every report (timings_s dropped), run CSV, sweep cases.csv, summary.json,
fault-sweep csv/json, exit codes and stdout (timing lines dropped), byte for byte."""
import json, os, sys, re, filecmp
base, new = sys.argv[1], sys.argv[2]
bad, n = [], 0
def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if k not in ('timings_s', 'timing', 'wall_s', 'elapsed_s', 'binary')}
    if isinstance(v, list): return [strip(x) for x in v]
    return v
for root, _, files in os.walk(base):
    for f in sorted(files):
        a = os.path.join(root, f); rel = os.path.relpath(a, base); b = os.path.join(new, rel)
        if f.endswith(('.png', '.svg', '.rrd')) or f == 'DONE': continue
        n += 1
        if not os.path.exists(b): bad.append(f'missing {rel}'); continue
        if f.endswith('.json'):
            ja, jb = strip(json.load(open(a))), strip(json.load(open(b)))
            if json.dumps(ja, sort_keys=True) != json.dumps(jb, sort_keys=True): bad.append(f'differs {rel}')
        elif f.endswith(('.stdout', '.stderr')):
            drop = lambda t: [l for l in t.replace(base, 'OUT').replace(new, 'OUT').splitlines() if not re.search(r'timings:|s wall|cases/s|real time', l)]
            da, db = drop(open(a).read()), drop(open(b).read())
            if da != db:
                bad.append(f'differs {rel}: ' + next((f'{x!r} vs {y!r}' for x, y in zip(da, db) if x != y), 'length'))
        else:
            if not filecmp.cmp(a, b, shallow=False): bad.append(f'differs {rel}')
print(f'{n} files compared, {len(bad)} differ')
for x in bad: print('  ', x)
