#!/usr/bin/env python3
"""Sensor and target reflectivity from Python: how the final wrist error of the physical
initialization moves with the paper's and the ink's true reflectance (the engine keeps
the configured ones, 0.85 and 0.05), and which trigger height minimises it.

    .venv/bin/python examples/python/reflectivity_study.py            # full (minutes)
    .venv/bin/python examples/python/reflectivity_study.py --quick    # a smoke run

Writes reflectivity.png (with matplotlib) and prints the trigger height
scipy.optimize.minimize_scalar finds (with scipy). Either missing is skipped with a
message; the sweeps run regardless.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

import coincide


def mean_abs_error_um(s: coincide.study.Study) -> tuple:
    """Mean |x| and |y| of the final wrist error over the runs that finished (µm)."""
    ok = s["status"] == "ok"
    return float(np.mean(np.abs(s["error_x_um"][ok]))), float(np.mean(np.abs(s["error_y_um"][ok])))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny sweeps, for a smoke run")
    ap.add_argument("--out", default="reflectivity.png", help="the figure (default: %(default)s)")
    a = ap.parse_args()
    runs = 1 if a.quick else 5

    sweeps = {}
    for param, values, label in [
        ("true-paper", (0.75, 0.95, 0.1 if a.quick else 0.05), "paper reflectance"),
        ("true-ink", (0.03, 0.15, 0.12 if a.quick else 0.03), "ink reflectance"),
    ]:
        s = coincide.study.sweep(param, values, runs=runs, progress=None)
        v = s["value"]
        xs = sorted(set(v))
        rows = []
        for x in xs:
            sel = (v == x) & (s["status"] == "ok")
            rows.append((x, float(np.mean(s["error_x_um"][sel])), float(np.mean(s["error_y_um"][sel]))))
        sweeps[label] = rows
        print(f"{label}:")
        for x, ex, ey in rows:
            print(f"  {x:5.3f}: error x {ex:8.2f} µm, y {ey:8.2f} µm")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: the figure is skipped (pip install matplotlib)")
    else:
        fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
        for ax, (label, rows) in zip(axes, sweeps.items()):
            x, ex, ey = zip(*rows)
            ax.plot(x, ex, "o-", label="x (radial)")
            ax.plot(x, ey, "s-", label="y (height)")
            ax.set_xlabel(f"true {label}")
            ax.set_ylabel("final wrist error (µm)")
            ax.axhline(0, color="grey", lw=0.5)
            ax.legend()
        fig.suptitle("coincide: the physical initialization vs the print's true reflectance")
        fig.savefig(a.out, dpi=120)
        print(f"wrote {a.out}")

    try:
        from scipy.optimize import minimize_scalar
    except ImportError:
        print("scipy is not installed: the trigger-height search is skipped (pip install scipy)")
        return 0

    def cost(h: float) -> float:
        # The uncompensated procedure (the report's), where the switch offsets move with h.
        s = coincide.study.repeatability(
            runs=2 if a.quick else 8, trigger_height=h, compensation="none", progress=False
        )
        ex, ey = mean_abs_error_um(s)
        return math.hypot(ex, ey)

    # The reference sensor can be calibrated to fire from 7.72 to 19.18 mm over paper 0.75
    # to 0.95 (a height outside that raises coincide.BadInput, naming the range).
    best = minimize_scalar(cost, bounds=(7.8, 14.0), method="bounded",
                           options={"maxiter": 3 if a.quick else 15, "xatol": 0.1})
    print(f"trigger height minimising the uncompensated error: {best.x:.2f} mm ({best.fun:.1f} µm)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
