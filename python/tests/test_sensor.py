"""coincide.Sensor: the curve and the edge against the command line's, and the
vectorised flux against the command line's scan (the same backend) and against the f64
reference integrator (an independent method), within 0.1 % of the peak."""

from __future__ import annotations

import numpy as np
import pytest

import coincide


def test_the_curve_is_the_clis(cli):
    s = coincide.Sensor.reference()
    heights = [4.0, 6.0, 8.0, 10.0, 12.0, 14.0]
    curve = s.curve(heights, reflectance=0.85)
    c = cli("sensor", "curve", "--heights", "4:14:2", "--reflectance", "0.85", "--format", "json")
    assert c.code == 0, c.stderr
    want = c.json()
    assert [p["flux_w"] for p in want["points"]] == list(curve.flux_w)
    assert (curve.v_on, curve.v_off) == (want["v_on"], want["v_off"])
    assert list(curve.height_mm) == heights
    # It fires coming down at the calibration height, 8 mm, and not above its window.
    assert curve.window_mm is not None
    assert curve.fired[2] and not curve.fired[-1]


def test_the_edge_is_the_clis(cli):
    s = coincide.Sensor.reference()
    pos = np.linspace(-3, 3, 13)
    e = s.edge(pos, height=8.0)
    c = cli("sensor", "edge", "--positions", "-3:3:0.5", "--height", "8", "--format", "json")
    assert c.code == 0, c.stderr
    want = c.json()
    assert np.allclose(e.position_mm, [p["position_mm"] for p in want["points"]], atol=1e-12)
    assert list(e.flux_w) == [p["flux_w"] for p in want["points"]]
    assert e.dark_to_light_mm == want["switch_mm"]["dark_to_light"]
    # Over the dark side the flux is below the light side's.
    assert e.flux_w[0] < e.flux_w[-1]


def test_a_sensor_file_is_its_settings(root):
    path = root / "sensors" / "cny70.toml"
    if not path.exists():
        pytest.skip("sensors/cny70.toml is not in this checkout")
    s = coincide.Sensor.from_file(path)
    assert s.path == str(path) and s.settings != coincide.Sensor.reference().settings


def test_the_flux_is_the_scans_at_the_same_poses(cli):
    # A scan across line A of the built-in target, the surface the paper's.
    c = cli("sensor", "scan", "--from=-10,-20", "--to=30,-20", "--step", "0.5", "--height", "8",
            "--surface", "0.85", "--backend", "cpu", "--format", "json")
    assert c.code == 0, c.stderr
    scan = c.json()
    pts = scan["points"]
    dx, dy = 40.0, 0.0
    azimuth = np.degrees(np.arctan2(dy, dx))
    poses = np.array([[p["x_mm"], p["y_mm"], 8.0, azimuth] for p in pts])
    s = coincide.Sensor.reference()
    flux = s.flux(poses)
    assert flux.shape == (len(pts),)
    assert np.array_equal(flux, [p["flux_w"] for p in pts])
    # The scene is made once and kept.
    assert np.array_equal(s.flux(poses), flux) and len(s._scenes) == 1


def test_the_flux_is_within_a_thousandth_of_the_peak_of_the_reference():
    s = coincide.Sensor.reference()
    rng = np.random.default_rng(7)
    # Poses near the T's outline, 4 to 12 mm up, any azimuth.
    n = 24
    poses = np.column_stack([
        rng.uniform(-5, 40, n), rng.uniform(-25, 25, n), rng.uniform(4, 12, n), rng.uniform(0, 360, n)
    ])
    fast = s.flux(poses, backend="cpu")
    ref = s.flux(poses, backend="reference")
    peak = s.curve([2.0, 3.0, 4.0, 5.0, 6.0], reflectance=0.85).flux_w.max()
    assert np.max(np.abs(fast - ref)) <= 1e-3 * peak


def test_the_flux_over_a_uniform_surface_is_the_curves():
    s = coincide.Sensor.reference()
    h = np.array([5.0, 8.0, 11.0])
    poses = np.column_stack([np.zeros(3), np.zeros(3), h, np.zeros(3)])
    flux = s.flux(poses, reflectance=0.5, backend="cpu")
    curve = s.curve(h, reflectance=0.5, backend="cpu")
    assert np.array_equal(flux, curve.flux_w)
    # And within a thousandth of the peak of the reference's.
    ref = s.curve(h, reflectance=0.5)
    assert np.max(np.abs(flux - ref.flux_w)) <= 1e-3 * ref.flux_w.max()
    v = s.signal(flux)
    assert np.allclose(v, curve.signal_v, rtol=1e-12)
    on, off = s.thresholds_v()
    assert on > off > 0
