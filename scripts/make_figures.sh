#!/usr/bin/env bash
# The pictures under docs/img: the paper's two figure styles for a 4D standard-map torus and for
# the built-in 6D CR3BP torus, and (when chromium is installed) a screenshot of the viewer.
# Usage: bash scripts/make_figures.sh [OUT_DIR]   (default docs/img; needs matplotlib)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/img}
mkdir -p "$out"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
tm() { if [ -x .venv/bin/torus-mesh ]; then .venv/bin/torus-mesh "$@"; else torus-mesh "$@"; fi; }
size=900x675

tm generate standard-map --n 4000 -o "$work/standard-map.csv"
tm mesh "$work/standard-map.csv" -o "$work/standard-map.npz" --scale standardize \
    --project q1,p1,p2 --quiet
for style in mesh cycles; do
  tm render "$work/standard-map.npz" -o "$out/standard-map-$style.png" --style "$style" \
      --dataset "4D coupled standard map" --size $size
done

tm demo --out "$work/cr3bp" --scale standardize --quiet
for style in mesh cycles; do
  tm render "$work/cr3bp/torus.npz" -o "$out/cr3bp-$style.png" --style "$style" \
      --dataset "6D CR3BP torus, Saturn-Enceladus L2 halo" --size $size
done

if command -v chromium >/dev/null; then
  tm view "$work/cr3bp/torus.npz" -o "$work/viewer.html" --project x,y,vz \
      --dataset "6D CR3BP torus"
  chromium --headless=new --no-sandbox --disable-gpu --enable-unsafe-swiftshader \
      --user-data-dir="$work/chromium" --hide-scrollbars --window-size=960,600 \
      --virtual-time-budget=5000 --screenshot="$out/viewer.png" "file://$work/viewer.html"
else
  echo "make_figures: chromium not found; $out/viewer.png left as it is"
fi
echo "make_figures: wrote $out"
