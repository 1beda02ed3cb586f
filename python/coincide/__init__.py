"""coincide: the automatic initialization of a robot arm against its work space (Yang &
Siegel, CMU-RI-TR-87-9, 1987), simulated with a physically modelled reflection sensor.

- :func:`init` runs one initialization and returns a :class:`Report`.
- :mod:`coincide.study` runs Monte Carlo studies (repeatability, sweeps, tolerance),
  whole or in shards, and merges them.
- :class:`Sensor` is the physical sensor on its own: its height curve, its response
  across an edge, and the flux at any poses over the target's artwork (vectorised).
- :class:`Recording` reads a run recorded with ``record=`` (HDF5) and replays it.

Errors are :class:`BadInput` (a ``ValueError``: the caller's input) and
:class:`RunError` (a ``RuntimeError``: a run that failed). Units: mm, deg, µm as the
names say.
"""

from __future__ import annotations

import json
import os
from typing import Any, Optional, Union

import numpy as np

from . import _native
from ._args import flatten, joints_text, options, sensor_options
from ._errors import BadInput, CoincideError, RunError
from ._recording import Recording, Replay
from ._report import FixedPoint, Point, Pose, PoseSteps, Report, events_array
from ._sensor import Curve, Edge, Sensor
from . import study

__version__: str = _native.version()

__all__ = [
    "init",
    "study",
    "Sensor",
    "Curve",
    "Edge",
    "Recording",
    "Replay",
    "Report",
    "Pose",
    "Point",
    "FixedPoint",
    "PoseSteps",
    "BadInput",
    "RunError",
    "CoincideError",
    "poses_near_the_target",
    "__version__",
]

PathLike = Union[str, "os.PathLike[str]"]


def poses_near_the_target(n: int) -> np.ndarray:
    """``n`` poses near the built-in target's outline, an (n, 4) array of x, y, h (mm) and
    the baseline's azimuth (deg), 0 to 3 mm off the outline, 4 to 12 mm up: the poses the
    Rust bench ``backends/flux_per_pose`` times, for :meth:`Sensor.flux`."""
    return _native.poses_near_the_target(int(n))


def init(
    rig: str = "sim",
    start: Any = None,
    true_start: Any = None,
    sensor: Any = None,
    backend: str = "auto",
    compensation: Any = "model",
    seed: Optional[int] = None,
    record: Optional[PathLike] = None,
    **engine: Any,
) -> Report:
    """Runs the initialization procedure once and returns its report.

    Every keyword is the ``coincide init`` option of the same name, with its default
    (``coincide init --help`` explains each); only ``rig`` defaults to ``"sim"`` here.

    Args:
        rig: ``"sim"`` (a simulated TeachMover in half-steps with the physical sensor
            over the rendered target), ``"analytic"`` (the report's model), or
            ``"live"`` (a TeachMover on ``port=``).
        start: the operator's start estimate (deg): three numbers (waist, shoulder,
            elbow), a mapping with any of those keys, or a :class:`Pose`.
        true_start: where a simulated arm really starts (deg), as ``start``.
        sensor: ``"physical"`` or ``"ideal"``, a :class:`Sensor`, or the path of a
            sensor's settings (TOML).
        backend: ``"auto"``, ``"cpu"``, ``"gpu"`` or ``"reference"``.
        compensation: ``"model"``, ``"none"``, or a calibration file.
        seed: the seed of the missed steps and the sensor noise.
        record: record the run to this new HDF5 file.
        **engine: any other option of ``coincide init`` by its name with ``_`` for
            ``-``: ``cycles=3``, ``trigger_height=9.0``, ``backlash=2``,
            ``missed_steps=0.01``, ``mount_offset=(0.5, 0)``, ``precise_waist=True``...

    Raises:
        BadInput: an unknown keyword, a value of the wrong type, NaN, a value out of range
            (the message is the one ``coincide init`` exits 2 with).
        RunError: the run failed (``pose_deg`` says where the arm stopped, where known).
    """
    keywords = dict(
        rig=rig,
        start=joints_text(start),
        true_start=joints_text(true_start),
        backend=backend,
        compensation=compensation,
        seed=seed,
        record=record,
    )
    for key in engine:
        if key in ("start_uncertainty",):
            engine[key] = joints_text(engine[key])
    args = flatten(options(keywords), options(sensor_options(sensor)), options(engine))
    report, columns, notes = _native.init(args)
    return Report(json.loads(report), events_array(columns, _native.EVENT_FIELDS), notes)
