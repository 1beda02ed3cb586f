#!/usr/bin/python3
"""Writes a recording of N rows (default 100,000: the schema's maximum): the rows of
fixtures/ideal-sim-backlash-rereads.h5 (a version-1 file: no checksums) repeated, each
repetition later in time, renumbered, with `/result` counting them. Used by the browser
tests for the page of the longest recording the reader accepts. Needs Debian's
python3-h5py."""
import shutil
import sys

import h5py
import numpy as np

src, dst = sys.argv[1], sys.argv[2]
n = int(sys.argv[3]) if len(sys.argv) > 3 else 100_000
shutil.copyfile(src, dst)
with h5py.File(dst, "r+") as f:
    rows = f["events"][:]
    attrs = dict(f["events"].attrs)
    span = float(rows["time_s"][-1]) + 0.01
    reps = -(-n // len(rows))
    out = np.concatenate([rows] * reps)[:n]
    out["index"] = np.arange(n, dtype=out["index"].dtype)
    out["time_s"] = out["time_s"] + span * (np.arange(n) // len(rows))
    del f["events"]
    ds = f.create_dataset("events", data=out)
    for k, v in attrs.items():
        ds.attrs[k] = v
    f["result"].attrs["events"] = np.array(n, dtype=f["result"].attrs["events"].dtype)
