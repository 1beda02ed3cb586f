"""coincide.Recording over the fixtures: the events as a structured array with the
recording's fields, the header, the report, and the replay (as `coincide replay`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import coincide
from coincide import _native

FIXTURES = ["ideal-analytic.h5", "ideal-sim-backlash-rereads.h5", "physical-cpu.h5",
            "physical-rendered.h5", "refused-start.h5", "live-emulator.h5", "h5py-written.h5"]


@pytest.mark.parametrize("name", FIXTURES)
def test_every_fixture_reads_and_replays_as_the_cli_replays_it(cli, root, name):
    path = root / "fixtures" / name
    rec = coincide.Recording(path)
    assert rec.events.dtype.names == tuple(_native.EVENT_FIELDS.split())
    assert list(rec.events["index"]) == list(range(len(rec)))
    replay = rec.replay()
    c = cli("replay", str(path), "--format", "json")
    want = c.json()
    assert replay.status == want["status"] and replay.matched == want["matched"]
    assert replay.ok == (c.code == 0)


def test_a_finished_recording_has_its_report_and_its_header(root):
    rec = coincide.Recording(root / "fixtures" / "ideal-analytic.h5")
    assert rec.complete and rec.result["status"] == "ok"
    assert rec.header["rig"] == "analytic" and rec.header["sensor"] == "ideal"
    assert isinstance(rec.header["arm"], dict) and isinstance(rec.header["engine"], dict)
    assert rec.report is not None and rec.report.requests == len(rec) == 19
    assert rec.report.final_pose.elbow_deg == pytest.approx(
        math.degrees(rec.events["true_elbow_rad"][-1]) % 360, abs=1e-9
    )


def test_a_live_recording_knows_no_true_pose(root):
    rec = coincide.Recording(root / "fixtures" / "live-emulator.h5")
    assert np.isnan(rec.events["true_waist_rad"]).all()
    assert rec.header["rig"] == "live"


def test_a_refused_run_has_no_report(root):
    rec = coincide.Recording(root / "fixtures" / "refused-start.h5")
    assert rec.result["status"] == "error" and rec.result["error"]
    assert rec.report is None


def test_the_events_are_what_h5py_reads(root):
    h5py = pytest.importorskip("h5py")
    path = root / "fixtures" / "physical-cpu.h5"
    rec = coincide.Recording(path)
    with h5py.File(path, "r") as f:
        ev = f["events"][:]
    assert len(ev) == len(rec)
    for name in ev.dtype.names:
        assert np.array_equal(ev[name], rec.events[name], equal_nan=True), name
