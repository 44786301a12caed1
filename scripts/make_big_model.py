"""A random stable model of N states, 2 inputs, 2 outputs (seeded), for timing `gain-cert gain`
near its `--max-states` limit (docs/performance.md).

    python3 scripts/make_big_model.py 996 > /tmp/m1000.json
"""
import json
import random
import sys

n = int(sys.argv[1]) if len(sys.argv) > 1 else 996
random.seed(1)
a = [[(random.uniform(-1, 1) * 0.1 if i != j else -(1 + i * 0.01)) for j in range(n)] for i in range(n)]
b = [[random.uniform(-1, 1) for _ in range(2)] for _ in range(n)]
c = [[random.uniform(-1, 1) for _ in range(n)] for _ in range(2)]
json.dump({"a": a, "b": b, "c": c}, sys.stdout)
