#!/bin/sh
# The cost of the default hit rule: bake the sample crate and Spot at 2048 x 2048 (4
# samples, all maps, EXR) with --hit first (the rule before) and with the default
# --hit front, alternating, RUNS times (default 4), and print per bake: pair, rule, total
# seconds, tile seconds (wall), ray-stage seconds, rays that met a back face first, and
# rays that baked one. Compare the rules within one run of this script: the machines
# are shared, so figures move between runs.
#
# Run from anywhere:   sh bench/hit_ab.sh      (RUNS=..., BAKECLI=... to change)
set -eu
cd "$(dirname "$0")/.."
BAKECLI=${BAKECLI:-.venv/bin/bakecli}
PYTHON=${PYTHON:-.venv/bin/python}
RUNS=${RUNS:-4}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT INT TERM
echo "pair rule seconds tiles_wall rays started_inside backface_hits"
i=0
while [ "$i" -lt "$RUNS" ]; do
    for pair in crate spot; do
        for hit in first front; do
            "$BAKECLI" bake "sample_assets/${pair}_low.obj" "sample_assets/${pair}_high.ply" \
                -o "$tmp/$pair-$hit" --size 2048 --hit "$hit" --json 2>/dev/null |
                "$PYTHON" -c "import json, sys; d = json.load(sys.stdin); t = d['timings']; \
print('$pair', '$hit', round(d['seconds'], 3), round(t['tiles_wall'], 3), \
round(t['rays'], 3), d['rays_started_inside'], d['backface_hits'])"
        done
    done
    i=$((i + 1))
done
