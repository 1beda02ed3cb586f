#!/usr/bin/env python3
"""The Python binding's cost against Rust's, on one machine, in one run (issue 24's bars):

- ``Sensor.flux`` on 65,536 poses near the T's outline (the poses of the Rust bench
  ``backends/flux_per_pose/cpu/65536``, from ``coincide.poses_near_the_target``): the
  median of --repeats calls, per pose, against the bench's figure given as
  --bench-us-per-pose (criterion's estimate, from ``cargo bench --bench backends``);
- a 1,000-run ``study.repeatability`` from Python against ``coincide study
  repeatability --runs 1000`` (the binary given as --cli), whole calls, median of
  --repeats.

Run it with the package and the binary of the same profile (scripts/python-speed.sh
builds both in release). Prints a table, and JSON with --json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

import coincide


def timed(f, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cli", default="target/release/coincide", help="the coincide binary (default: %(default)s)")
    ap.add_argument("--poses", type=int, default=65536, help="poses per flux call (default: %(default)s)")
    ap.add_argument("--runs", type=int, default=1000, help="runs of the study (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=15, help="calls timed, median taken (default: %(default)s)")
    ap.add_argument("--bench-us-per-pose", type=float, help="the Rust bench's time per pose (µs)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    a = ap.parse_args()

    s = coincide.Sensor.reference()
    poses = coincide.poses_near_the_target(a.poses)
    s.flux(poses[:64], backend="cpu")  # tables and outline made before timing
    # From Python and in Rust alone, interleaved, so that both see the same machine (a
    # shared machine's load comes and goes): the medians, and the least of each.
    py_times, rust_times = [], []
    scene = s.scene(None, "cpu")
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        s.flux(poses, backend="cpu")
        py_times.append(time.perf_counter() - t0)
        rust_times += scene.time_rust_flux(a.poses, 1)
    flux_s = statistics.median(py_times)
    us_per_pose = flux_s / a.poses * 1e6
    rust_us = statistics.median(rust_times) / a.poses * 1e6

    py_s = timed(lambda: coincide.study.repeatability(runs=a.runs, progress=False), max(1, min(3, a.repeats // 2)))
    cmd = [a.cli, "--quiet", "study", "repeatability", "--runs", str(a.runs), "--format", "json"]
    cli_s = timed(lambda: subprocess.run(cmd, check=True, capture_output=True), max(1, min(3, a.repeats // 2)))

    out = {
        "flux_poses": a.poses,
        "flux_us_per_pose_python": us_per_pose,
        "flux_us_per_pose_bench": a.bench_us_per_pose,
        "flux_ratio": None if a.bench_us_per_pose is None else us_per_pose / a.bench_us_per_pose,
        "flux_us_per_pose_rust_in_process": rust_us,
        "flux_ratio_in_process": us_per_pose / rust_us,
        "flux_ratio_in_process_least": min(py_times) / min(rust_times),
        "study_runs": a.runs,
        "study_s_python": py_s,
        "study_s_cli": cli_s,
        "study_ratio": py_s / cli_s,
    }
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"Sensor.flux, {a.poses} poses: {us_per_pose:.3f} µs/pose from Python", end="")
        if a.bench_us_per_pose:
            print(f", bench {a.bench_us_per_pose:.3f} µs/pose: {out['flux_ratio']:.3f}×")
        else:
            print()
        print(f"  in Rust alone, interleaved: {rust_us:.3f} µs/pose: {out['flux_ratio_in_process']:.3f}× (least of each: {out['flux_ratio_in_process_least']:.3f}×)")
        print(f"study.repeatability, {a.runs} runs: Python {py_s:.2f} s, CLI {cli_s:.2f} s: {out['study_ratio']:.3f}×")
    return 0


if __name__ == "__main__":
    sys.exit(main())
