#!/usr/bin/env bash
# The Python binding's cost against Rust's (issue 24), everything in release on this
# machine, in one run: the Rust bench backends/flux_per_pose/cpu/65536, then
# scripts/python-speed.py with the package built by `maturin develop --release` into
# .venv/ and target/release/coincide. Takes a release build (about 20 min on 2 cores the
# first time).
set -euo pipefail
cd "$(dirname "$0")/.."
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
target="${CARGO_TARGET_DIR:-target}"
# The virtual environment's packages only: the package itself is built in release below.
test -x .venv/bin/python || python3 -m venv .venv
.venv/bin/python -m pip install --quiet --disable-pip-version-check "maturin>=1.9,<2" patchelf "numpy>=1.21"
cargo build --release --quiet --bin coincide
(cd python && VIRTUAL_ENV="$PWD/../.venv" PATH="$PWD/../.venv/bin:$PATH" ../.venv/bin/maturin develop --release --quiet)
cargo bench --quiet -p coincide-benches --bench backends -- 'flux_per_pose/cpu/65536' 2>&1 | tee /tmp/coincide-bench.txt
# criterion prints "time:   [low est high]"; the estimate is per call of 65,536 poses.
est=$(grep -A1 'flux_per_pose/cpu/65536' /tmp/coincide-bench.txt | grep -o 'time: *\[[^]]*\]' | awk '{print $4, $5}')
read -r value unit <<<"$est"
case "$unit" in
  ns) us=$(python3 -c "print($value/1e3/65536)") ;;
  µs|us) us=$(python3 -c "print($value/65536)") ;;
  ms) us=$(python3 -c "print($value*1e3/65536)") ;;
  s) us=$(python3 -c "print($value*1e6/65536)") ;;
  *) echo "cannot read the bench's time: '$est'" >&2; exit 1 ;;
esac
.venv/bin/python scripts/python-speed.py --cli "$target/release/coincide" --bench-us-per-pose "$us" "$@"
echo "the release build is installed in .venv/; make python puts the development build back" >&2
