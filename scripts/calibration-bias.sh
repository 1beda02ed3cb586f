#!/usr/bin/env bash
# The calibration's bias bar (issue 22): for each way the simulated robot's sensor, print
# and mount differ from the configured model, `coincide calibrate` on that robot, then
# `study repeatability` over its start region with the calibration file, which runs every
# draw three ways (the file, the configured model alone, no compensation).
#
#   scripts/calibration-bias.sh [RUNS] [OUT_DIR]      (defaults: 100, target/calibration-bias)
#
# Writes OUT_DIR/bias.md (a Markdown table: mean ± sd of the final wrist error in x and y,
# and the largest mean joint error, in half-steps) and each case's files. Uses the debug
# build of the binary (`cargo build --bin coincide` first).
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-100}
OUT=${2:-target/calibration-bias}
BIN=${COINCIDE:-target/debug/coincide}
mkdir -p "$OUT"
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
"$BIN" sensor config 2>/dev/null > "$OUT/reference.toml"

# A sensor file: the reference with one value replaced ("section key value").
sensor() {
  python3 - "$OUT/reference.toml" "$1" "$2" "$3" <<'PY'
import sys
path, section, key, value = sys.argv[1:]
out, current = [], None
for line in open(path):
    s = line.strip()
    if s.startswith('['):
        current = s.strip('[]')
    if current == section and s.split('=')[0].strip() == key:
        line = f"{key} = {value}\n"
    out.append(line)
sys.stdout.write(''.join(out))
PY
}

cases=()
add() { cases+=("$1|$2"); }
for v in 0.75 0.95; do printf 'paper = %s\n' "$v" > "$OUT/paper-$v.toml"; add "true paper $v" "--true-inks $OUT/paper-$v.toml"; done
for v in 0.03 0.15; do printf 'carbon-black = %s\n' "$v" > "$OUT/ink-$v.toml"; add "true ink $v" "--true-inks $OUT/ink-$v.toml"; done
for v in 14 26; do sensor emitter exponent "$v.0" > "$OUT/emitter-$v.toml"; add "emitter exponent $v" "--true-sensor $OUT/emitter-$v.toml"; done
for v in 7 13; do sensor receiver exponent "$v.0" > "$OUT/receiver-$v.toml"; add "receiver exponent $v" "--true-sensor $OUT/receiver-$v.toml"; done
for v in 4.0 6.0; do sensor geometry separation_mm "$v" > "$OUT/separation-$v.toml"; add "separation $v mm" "--true-sensor $OUT/separation-$v.toml"; done
for v in 8.0 12.0; do sensor geometry crossing_distance_mm "$v" > "$OUT/crossing-$v.toml"; add "crossing distance $v mm" "--true-sensor $OUT/crossing-$v.toml"; done
for v in 0.5,0 -0.5,0 0,0.5 0,-0.5 0.35,0.35 -0.35,-0.35; do add "mount offset $v mm" "--mount-offset=$v"; done

{
  echo "| the robot differs from the model by | calibrated x (µm) | calibrated y (µm) | largest mean joint error (half-steps) | model only x (µm) | model only y (µm) | none x (µm) |"
  echo "|---|---|---|---|---|---|---|"
} > "$OUT/bias.md"
for c in "${cases[@]}"; do
  name=${c%%|*}; opts=${c#*|}
  tag=$(echo "$name" | tr ' ,' '__')
  rm -f "$OUT/$tag.cal.toml"
  # shellcheck disable=SC2086
  "$BIN" calibrate $opts --out "$OUT/$tag.cal.toml" --format json > "$OUT/$tag.cal.json" 2> "$OUT/$tag.cal.log"
  # shellcheck disable=SC2086
  "$BIN" study repeatability --runs "$RUNS" -q $opts --compensation "$OUT/$tag.cal.toml" --out "$OUT/$tag" > "$OUT/$tag.log" 2>&1
  python3 - "$OUT/$tag/repeatability.json" "$OUT/$tag.cal.json" "$name" >> "$OUT/bias.md" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
f = lambda s: f"{s['mean']:+.1f} ± {s['std']:.1f}"
j = max(abs(d['joint_error_half_steps'][k]['mean']) for k in ('waist', 'shoulder', 'elbow'))
print(f"| {sys.argv[3]} | {f(d['error_um']['x'])} | {f(d['error_um']['y'])} | {j:.2f} | "
      f"{f(d['model_only']['error_um']['x'])} | {f(d['model_only']['error_um']['y'])} | "
      f"{d['uncompensated']['error_um']['x']['mean']:+.0f} |")
PY
  tail -1 "$OUT/bias.md"
done
