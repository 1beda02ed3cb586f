#!/usr/bin/env bash
# The fuzz targets of coincide (fuzz/), with cargo fuzz on the machine's stable compiler
# (RUSTC_BOOTSTRAP=1 lets it take libFuzzer's -Z flags; a new machine has no nightly).
#
#   scripts/fuzz.sh smoke [TARGET...]      every kept input, then 20,000 new ones per
#                                          target (CI; a minute or two once built)
#   scripts/fuzz.sh campaign [TARGET...]   10 million executions or FUZZ_SECONDS
#                                          (default 1800) per target, whichever first;
#                                          prints the counts the README cites
#
# A crash is saved by libFuzzer under fuzz/artifacts/TARGET/; once fixed, copy it into
# fuzz/regressions/TARGET/ so every later smoke run replays it.
set -euo pipefail
cd "$(dirname "$0")/../fuzz"
export RUSTC_BOOTSTRAP=1
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"

mode="${1:-smoke}"
shift || true
all=(settings artwork serial_lines sensor_board_lines recording shard_merge)
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=("${all[@]}")

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz: installing cargo-fuzz from crates.io"
    cargo install cargo-fuzz --locked --quiet
fi

# Per-target flags: libhdf5 (C, not ours) leaks on some error paths of damaged files,
# so the recording target runs without LeakSanitizer's report.
extra() {
    case "$1" in
        recording) echo "-detect_leaks=0" ;;
        *) echo "-detect_leaks=1" ;;
    esac
}

# Per-target limits: input size (bytes) and memory.
max_len() {
    case "$1" in
        artwork) echo 65536 ;;
        recording) echo 65536 ;;
        shard_merge) echo 65536 ;;
        *) echo 8192 ;;
    esac
}


for t in "${targets[@]}"; do
    if [ "$t" = recording ]; then export ASAN_OPTIONS=detect_leaks=0; else unset ASAN_OPTIONS; fi
    cargo fuzz build -O "$t" >/dev/null
    mkdir -p "corpus/$t" "regressions/$t"
    case "$mode" in
        smoke)
            work="$(mktemp -d)"
            cp -r "corpus/$t/." "$work/"
            log="$(mktemp)"
            if ! cargo fuzz run -O "$t" "$work" "regressions/$t" -- \
                -runs="${FUZZ_SMOKE_RUNS:-20000}" -max_len="$(max_len "$t")" -timeout=10 -rss_limit_mb=2048 "$(extra "$t")" \
                >"$log" 2>&1; then
                tail -40 "$log"
                echo "fuzz smoke: $t FAILED (the input is under fuzz/artifacts/$t/)"
                exit 1
            fi
            echo "fuzz smoke: $t: $(grep -o 'Done [0-9]* runs in [0-9]* second(s)' "$log")"
            rm -rf "$work" "$log"
            ;;
        campaign)
            seconds="${FUZZ_SECONDS:-1800}"
            log="fuzz-$t.log"
            cargo fuzz run -O "$t" "corpus/$t" "regressions/$t" -- \
                -runs=10000000 -max_total_time="$seconds" -max_len="$(max_len "$t")" \
                -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 "$(extra "$t")" >"$log" 2>&1 || {
                tail -40 "$log"
                echo "fuzz campaign: $t FAILED (the input is under fuzz/artifacts/$t/)"
                exit 1
            }
            echo "fuzz campaign: $t: $(grep -o 'Done [0-9]* runs in [0-9]* second(s)' "$log"), $(grep -o 'stat::peak_rss_mb: *[0-9]*' "$log" | tr -s ' ')"
            ;;
        *)
            echo "usage: scripts/fuzz.sh smoke|campaign [TARGET...]" >&2
            exit 2
            ;;
    esac
done
