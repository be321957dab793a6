#!/usr/bin/env bash
# SHA-256 digests of render, dataset and sweep outputs made with fixed seeds.
# usage: scripts/output_digests.sh REPO OUTFILE   (REPO with a .venv/; prints the temporary output folder)
# Same seed, same bytes: compare two checkouts by diffing their OUTFILEs (manifests and index.jsonl,
# which carry versions and the code digest, are left out).
set -eu
REPO=$1; OUT=$2; T=$(mktemp -d)
cd "$REPO"
LB=.venv/bin/laserbench
$LB render --inclination-deg 20 --altitude 1 --lighting sun --texture concrete --frames 3 --seed 1 --laser-off-frames --exr --quiet --out $T/render >/dev/null
$LB render --inclination-deg 10 --lighting indoor --bandpass-fwhm-nm 10 --frames 2 --seed 7 --quiet --out $T/render2 >/dev/null
$LB dataset scenes/datasets/ci_small.toml --out $T/ds --workers 2 >/dev/null 2>&1
$LB sweep --lux 1000,30000 --bandpass none,10 --method threshold,difference --threshold threshold=120 --threshold difference=auto,120 --frames 2 --seed 3 --quiet --out $T/sweep >/dev/null
cd $T
find . -type f ! -name manifest.json ! -name '*.png' -o -type f -name '*.png' | sort | while read f; do
  case "$f" in *manifest*|*index.jsonl|*.lock) continue;; esac
  echo "$(sha256sum "$f" | cut -c1-64) $f"
done > "$OUT"
echo "$T"
