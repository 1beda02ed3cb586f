#!/usr/bin/python3
"""Writes a recording that the current engine does not replay: a copy of
fixtures/ideal-sim-backlash-rereads.h5 (a version-1 file: no checksums) with request 5's
rotation changed by 1 %, as tests/record.rs tampers it. Used by the browser tests for the
page of `coincide view --replay`. Needs Debian's python3-h5py."""
import shutil
import sys

import h5py

src, dst = sys.argv[1], sys.argv[2]
shutil.copyfile(src, dst)
with h5py.File(dst, "r+") as f:
    rows = f["events"][:]
    rows[5]["delta_rad"] *= 1.01
    f["events"][:] = rows
