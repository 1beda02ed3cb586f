"""A run's report as classes with attributes: what ``coincide init --format json`` prints,
read into typed fields. ``Report.to_dict()`` gives that JSON back, key for key."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np


@dataclass(frozen=True)
class Pose:
    """A pose of the arm (deg): waist, shoulder (link L1 above the horizontal), elbow
    (link L2's absolute angle from the forward horizontal, in [0, 360))."""

    waist_deg: float
    shoulder_deg: float
    elbow_deg: float

    @classmethod
    def _of(cls, d: Optional[dict]) -> Optional["Pose"]:
        if d is None:
            return None
        return cls(d["waist_deg"], d["shoulder_deg"], d["elbow_deg"])

    def __iter__(self):
        return iter((self.waist_deg, self.shoulder_deg, self.elbow_deg))


@dataclass(frozen=True)
class Point:
    """A point of the arm's plane: x radial from the waist axis, y the height (units in
    the attribute's name: ``wrist_mm`` in mm, ``error_um`` in µm)."""

    x: float
    y: float

    @classmethod
    def _of(cls, d: Optional[dict]) -> Optional["Point"]:
        return None if d is None else cls(d["x"], d["y"])


@dataclass(frozen=True)
class FixedPoint:
    """The coincidence pose the engine reports, and its wrist point (mm)."""

    pose: Pose
    wrist_mm: Point


@dataclass(frozen=True)
class PoseSteps:
    """A pose in degrees and in half-steps (waist, shoulder, elbow)."""

    pose: Pose
    half_steps: tuple

    @classmethod
    def _of(cls, d: Optional[dict]) -> Optional["PoseSteps"]:
        if d is None:
            return None
        h = d["half_steps"]
        return cls(Pose._of(d["pose"]), (h["waist"], h["shoulder"], h["elbow"]))


def events_array(columns: dict, fields: str) -> np.ndarray:
    """Event columns as one numpy structured array, fields in the recording's order."""
    names = fields.split()
    return np.rec.fromarrays([columns[n] for n in names], names=names).view(np.ndarray)


class Report:
    """A finished run.

    Attributes:
        status: ``"ok"``.
        rig: ``"analytic"``, ``"sim"`` or ``"live"``.
        start: the operator's start estimate; ``true_start`` where the simulated arm
            started elsewhere.
        final_pose: the rig's true final pose (the engine's estimate where the rig cannot
            know it).
        wrist_mm: the wrist point W at the final pose (mm).
        fixed_point: the coincidence pose the engine reports and its wrist point (the
            reported wrist).
        error_um: true wrist − reported wrist (µm), where the truth is known (also
            ``residual_um``).
        offsets: what to add to the registers to get work-space angles; ``registers``
            the registers at the end.
        cycles: shoulder/elbow cycles run; ``cycle_wrist_heights_mm`` W's height after
            each step 2 (mm, where the truth is known).
        requests, seeks: requests sent, and of those the seeks; ``edges`` every edge read.
        events: every request and its answer, as a numpy structured array with the
            recording's ``/events`` fields (angles in rad).
        sensor, engine, truth: the sensor, the engine's settings and the simulation's
            truth, as the JSON has them (dicts).
        notes: what the run wrote besides its report (backend notes), as text.
    """

    def __init__(self, report: dict, events: np.ndarray, notes: str = "") -> None:
        self._dict = report
        self.events = events
        self.notes = notes
        # Reports recorded by older versions lack some fields: those are None.
        r = report
        self.status: str = r["status"]
        self.rig: str = r.get("rig")
        self.half_steps_moved: int = r.get("half_steps_moved")
        self.sensor: dict = r.get("sensor")
        self.sensor_evaluations: Optional[int] = r.get("sensor_evaluations")
        self.sensor_dispatches: Optional[int] = r.get("sensor_dispatches")
        self.wall_time_s: float = r.get("wall_time_s")
        self.seed: int = r.get("seed")
        self.start = Pose._of(r.get("start"))
        self.true_start = Pose._of(r.get("true_start"))
        self.final_pose = Pose._of(r.get("final_pose"))
        self.wrist_mm = Point._of(r.get("wrist_mm"))
        fp = r.get("fixed_point") or {}
        self.fixed_point = FixedPoint(Pose._of(fp.get("pose")), Point._of(fp.get("wrist_mm")))
        self.error_um = Point._of(r.get("error_um"))
        self.truth_known: bool = r.get("truth_known")
        self.offsets = PoseSteps._of(r.get("offsets"))
        self.registers = PoseSteps._of(r.get("registers"))
        self.cycles: int = r.get("cycles")
        self.cycle_wrist_heights_mm: list = r.get("cycle_wrist_heights_mm")
        self.line_b_radial_mm: float = r.get("line_b_radial_mm")
        self.requests: int = r.get("requests")
        self.seeks: int = r.get("seeks")
        self.edges: list = r.get("edges")
        self.engine: dict = r.get("engine")
        self.target: str = r.get("target")
        self.misplace_e_mm: float = r.get("misplace_e_mm")
        self.truth: Optional[dict] = r.get("truth")

    @property
    def reported_wrist_mm(self) -> Point:
        """The wrist point of the pose the engine reports (mm)."""
        return self.fixed_point.wrist_mm

    @property
    def residual_um(self) -> Optional[Point]:
        """True wrist − reported wrist (µm), where the truth is known."""
        return self.error_um

    def to_dict(self) -> dict:
        """The report as ``coincide init --format json`` prints it, key for key."""
        return copy.deepcopy(self._dict)

    def __repr__(self) -> str:
        e = self.error_um
        err = f", error_um=({e.x:.2f}, {e.y:.2f})" if e else ""
        return (
            f"Report(status={self.status!r}, rig={self.rig!r}, final_pose={self.final_pose}, "
            f"cycles={self.cycles}{err})"
        )
