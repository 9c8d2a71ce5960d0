#!/usr/bin/env bash
# Renders the PNGs in this folder with the service's own plots, from the repository root:
#   bash docs/images/render.sh [path/to/flightrisk]
# The sweeps are the shipped examples (the Helsinki one also at a 0.28 risk limit, which
# splits its goals either side of the limit); the wind maps are two shipped sites at 10 m.
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=${1:-target/release/flightrisk}
out=docs/images
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python3 -c 'import json, sys; r = json.load(open("examples/helsinki-sweep.json")); r["risk_limit"] = 0.28; json.dump(r, sys.stdout)' \
  > "$work/helsinki-028.json"
for request in examples/campus-sweep.json examples/helsinki-sweep.json "$work/helsinki-028.json"; do
  name=$(basename "$request" .json)
  "$bin" sweep "$request" --out "$work/$name" --threads 2
  cp "$work/$name/sweep.png" "$out/sweep-${name%-sweep}.png"
done
for site in campus helsinki-erottaja; do
  "$bin" windfield plot "windfields/$site" --direction 270 --height 10 --out "$out/wind-$site.png"
done
