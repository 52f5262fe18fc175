#!/usr/bin/env bash
# Every shared real-world SUMO scene through `epgsim run SCENE.sumo.cfg` (docs/sumo_files.md):
# exit status, wall time, decisions and tracebacks per scene, into results/benchmarks/sumo_scenes.txt.
set -uo pipefail
cd "$(dirname "$0")/../.."
out=results/benchmarks/sumo_scenes.txt
tmp=$(mktemp -d)
: > "$out.tmp"
for cfg in ../shared/data/sumo_*_scenes/*/*.sumo.cfg; do
  n=$(basename "$cfg" .sumo.cfg)
  start=$(date +%s.%N)
  .venv/bin/epgsim run "$cfg" --out "$tmp/$n" > "$tmp/$n.log" 2>&1
  rc=$?
  wall=$(echo "$(date +%s.%N) - $start" | bc)
  decisions=$(grep -o "^[0-9]* decisions in" "$tmp/$n.log" | cut -d' ' -f1)
  printf "%s rc=%d wall_s=%.1f decisions=%s tracebacks=%d road_end_warnings=%d\n" "$n" "$rc" "$wall" "${decisions:--}" \
    "$(grep -c Traceback "$tmp/$n.log")" "$(grep -c "drove past the road's end" "$tmp/$n.log")" >> "$out.tmp"
done
mv "$out.tmp" "$out"
rm -rf "$tmp"
