"""coincide.init: the report against the command line's JSON for the same options, its
typed attributes, its events, and a recording of it."""

from __future__ import annotations

import math

import numpy as np
import pytest

import coincide

# The wall time is measured, so it differs between two runs of the same spec.
MEASURED = {"wall_time_s"}


def same_json(a, b, path="") -> list:
    """Where two JSON values differ, key for key (floats exactly: the same run gives the
    same bits)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        if set(a) != set(b):
            out.append(f"{path}: keys {sorted(set(a) ^ set(b))}")
        for k in set(a) & set(b):
            if k not in MEASURED:
                out += same_json(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} vs {len(b)} items"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in same_json(x, y, f"{path}[{i}]")]
    return [] if a == b else [f"{path}: {a!r} vs {b!r}"]


@pytest.mark.parametrize(
    "keywords, args",
    [
        ({"rig": "sim"}, ["--rig", "sim"]),
        (
            {"rig": "sim", "start": (-7.5, 37, 278), "true_start": {"waist": -8.5}, "seed": 3,
             "backlash": 1, "missed_steps": 0.001, "cycles": 2},
            ["--rig", "sim", "--start", "waist=-7.5,shoulder=37,elbow=278",
             "--true-start", "waist=-8.5", "--seed", "3", "--backlash", "1",
             "--missed-steps", "0.001", "--cycles", "2"],
        ),
        ({"rig": "analytic"}, []),
        ({"rig": "sim", "sensor": "ideal", "compensation": "none"},
         ["--rig", "sim", "--sensor", "ideal", "--compensation", "none"]),
    ],
)
def test_the_report_is_the_clis_json_key_for_key(cli, keywords, args):
    report = coincide.init(**keywords)
    c = cli("init", *args, "--format", "json")
    assert c.code == 0, c.stderr
    want = c.json()
    got = report.to_dict()
    assert same_json(got, want) == []
    assert set(got) == set(want)


def test_the_attributes_are_the_reports_fields_typed():
    r = coincide.init(rig="sim", seed=2)
    d = r.to_dict()
    assert r.status == "ok" and r.rig == "sim"
    assert isinstance(r.final_pose, coincide.Pose)
    assert r.final_pose == coincide.Pose(**d["final_pose"])
    assert (r.wrist_mm.x, r.wrist_mm.y) == (d["wrist_mm"]["x"], d["wrist_mm"]["y"])
    assert r.reported_wrist_mm == coincide.Point(**d["fixed_point"]["wrist_mm"])
    assert r.residual_um == r.error_um == coincide.Point(**d["error_um"])
    # The residual is true wrist − reported wrist, in µm.
    assert math.isclose(r.error_um.x, (r.wrist_mm.x - r.reported_wrist_mm.x) * 1e3, abs_tol=1e-6)
    assert r.cycles == d["cycles"] >= 1
    assert r.offsets.half_steps == tuple(d["offsets"]["half_steps"][j] for j in ("waist", "shoulder", "elbow"))
    assert r.truth_known is True
    assert "Report(status='ok'" in repr(r)


def test_the_events_are_every_request_and_answer():
    r = coincide.init(rig="sim")
    ev = r.events
    assert isinstance(ev, np.ndarray) and ev.dtype.names is not None
    assert len(ev) == r.requests
    assert list(ev["index"]) == list(range(r.requests))
    # The last registers are the report's (half-steps).
    last = ev[-1]
    assert (last["reg_waist_half_steps"], last["reg_shoulder_half_steps"], last["reg_elbow_half_steps"]) == r.registers.half_steps
    # The simulation knows the truth; its last pose is the final pose (rad vs deg).
    assert math.isclose(math.degrees(last["true_waist_rad"]), r.final_pose.waist_deg, abs_tol=1e-9)
    assert int((ev["request"] == 2).sum()) == r.seeks


def test_a_start_means_the_same_as_three_numbers_a_mapping_a_pose_or_text():
    a = coincide.init(rig="analytic", start=(-7, 38, 277))
    b = coincide.init(rig="analytic", start={"waist": -7})
    c = coincide.init(rig="analytic", start=coincide.Pose(-7, 38, 277))
    d = coincide.init(rig="analytic", start="waist=-7")
    assert a.final_pose == b.final_pose == c.final_pose == d.final_pose
    assert a.start == coincide.Pose(-7.0, 38.0, 277.0)


def test_a_recorded_run_reads_back_and_replays(tmp_path):
    path = tmp_path / "run.h5"
    r = coincide.init(rig="sim", record=path)
    rec = coincide.Recording(path)
    assert rec.complete and len(rec) == r.requests
    assert np.array_equal(rec.events["reg_elbow_half_steps"], r.events["reg_elbow_half_steps"])
    assert rec.report is not None and rec.report.final_pose == r.final_pose
    assert rec.header["rig"] == "sim" and rec.header["seed"] == r.seed
    replay = rec.replay()
    assert replay.ok and replay.matched == r.requests
    # A recording is never overwritten.
    with pytest.raises(coincide.BadInput):
        coincide.init(rig="sim", record=path)
