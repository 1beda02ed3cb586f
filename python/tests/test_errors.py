"""Bad input raises coincide.BadInput (a ValueError) with the message `coincide` exits 2
with for the same input; a failed run raises coincide.RunError (a RuntimeError), as the
command line exits 1. Every error carries its parts as attributes."""

from __future__ import annotations

import math

import numpy as np
import pytest

import coincide


def refused(call):
    with pytest.raises(coincide.BadInput) as e:
        call()
    assert isinstance(e.value, ValueError)
    return e.value


@pytest.mark.parametrize(
    "keywords, args",
    [
        # An unknown keyword is an unknown option.
        ({"rig": "sim", "no_such_option": 1}, ["--rig", "sim", "--no-such-option", "1"]),
        # A wrong type: a seed is a whole number.
        ({"rig": "sim", "seed": "abc"}, ["--rig", "sim", "--seed", "abc"]),
        ({"rig": "sim", "cycles": 2.5}, ["--rig", "sim", "--cycles", "2.5"]),
        ({"rig": "sim", "cycles": {"a": 1}}, ["--rig", "sim", "--cycles", "{'a': 1}"]),
        # NaN, and a number out of range.
        ({"rig": "sim", "missed_steps": math.nan}, ["--rig", "sim", "--missed-steps", "NaN"]),
        ({"rig": "sim", "trigger_height": math.inf}, ["--rig", "sim", "--trigger-height", "inf"]),
        ({"rig": "sim", "missed_steps": 1.5}, ["--rig", "sim", "--missed-steps", "1.5"]),
        ({"rig": "sim", "start": (-8, 38, math.nan)},
         ["--rig", "sim", "--start", "waist=-8,shoulder=38,elbow=NaN"]),
        # A rig that does not exist, a file that does not.
        ({"rig": "moon"}, ["--rig", "moon"]),
        ({"rig": "sim", "sensor": "/no/such/sensor.toml"},
         ["--rig", "sim", "--sensor-file", "/no/such/sensor.toml"]),
    ],
)
def test_bad_input_is_refused_with_the_clis_message(cli, keywords, args):
    e = refused(lambda: coincide.init(**keywords))
    c = cli("init", *args)
    assert c.code == 2, c.stderr
    assert e.message == c.error
    assert str(e) == e.message


def test_an_option_out_of_range_names_its_parts():
    e = refused(lambda: coincide.init(rig="sim", missed_steps=1.5))
    assert e.kind == "out_of_range"
    assert e.name == "--missed-steps" and e.value == "1.5"
    assert e.expected and e.fields["name"] == "--missed-steps"


def test_an_unreadable_recording_is_refused_as_replay_refuses_it(cli, tmp_path):
    for content in (b"not an HDF5 file\n", b""):
        p = tmp_path / "bad.h5"
        p.write_bytes(content)
        e = refused(lambda: coincide.Recording(p))
        c = cli("replay", str(p))
        assert c.code == 2, c.stderr
        assert e.message == c.error
    e = refused(lambda: coincide.Recording(tmp_path / "missing.h5"))
    assert "missing.h5" in e.message


def test_a_failed_run_is_a_run_error_with_where_the_arm_stopped(cli):
    with pytest.raises(coincide.RunError) as e:
        coincide.init(rig="sim", dead_sensor=True, start_uncertainty=(1, 1, 1))
    assert isinstance(e.value, RuntimeError) and not isinstance(e.value, ValueError)
    c = cli("init", "--rig", "sim", "--dead-sensor", "--start-uncertainty", "waist=1,shoulder=1,elbow=1")
    assert c.code == 1, c.stderr
    assert e.value.message == c.error
    assert e.value.kind == "run"
    assert len(e.value.pose_deg) == 3 and all(math.isfinite(v) for v in e.value.pose_deg)


def test_the_sensor_and_the_studies_refuse_bad_input_too():
    s = coincide.Sensor.reference()
    refused(lambda: s.flux(np.zeros((3, 3))))
    refused(lambda: s.flux([[0.0, 0.0, math.nan, 0.0]]))
    refused(lambda: s.flux([[0.0, 0.0, -1.0, 0.0]]))
    refused(lambda: s.flux("poses"))
    refused(lambda: s.flux(np.zeros((1, 4)) + [0, 0, 8, 0], colour="red"))
    refused(lambda: s.curve([8.0], reflectance=1.5))
    refused(lambda: s.curve(["high"]))
    refused(lambda: s.edge([0.0], height="8"))
    refused(lambda: s.edge([0.0], emitter="left"))
    refused(lambda: s.curve([8.0], backend="quantum"))
    refused(lambda: coincide.Sensor.from_file("/no/such/sensor.toml"))
    refused(lambda: coincide.study.repeatability(runs=0))
    refused(lambda: coincide.study.repeatability(runs=4, no_such_option=1))
    refused(lambda: coincide.study.repeatability(runs=4, shard=(2, 2)))
    refused(lambda: coincide.study.repeatability(runs=4, shard=3))
