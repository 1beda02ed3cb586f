"""A recorded run (``coincide init --record FILE.h5``): its configuration, its events as a
numpy structured array, its result, and its replay against the current engine."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

from . import _native
from ._report import Report, events_array

PathLike = Union[str, "os.PathLike[str]"]


@dataclass(frozen=True)
class Replay:
    """A replay (``coincide replay FILE``): the recorded observations fed to the current
    engine, its requests compared with the recorded ones.

    ``status`` is ``"matches"`` or ``"diverged"`` (or ``"stopped"``); ``matched`` the
    requests that matched; ``detail`` the rest as the JSON has it."""

    status: str
    matched: int
    tolerance_deg: float
    detail: dict
    raw: dict

    @property
    def ok(self) -> bool:
        """The replay matches the recording."""
        return self.status == "matches"

    def to_dict(self) -> dict:
        """As ``coincide replay FILE --format json`` prints it."""
        return json.loads(json.dumps(self.raw))


class Recording:
    """A recording, opened and checked as ``coincide replay`` checks it (sizes, schema,
    version, every field, the rows' SHA-256). Raises :class:`coincide.BadInput` for a file
    that is not a readable recording, with the message ``coincide replay`` exits 2 with.

    Attributes:
        path: the file.
        complete: false for a recording whose writer stopped before the end of the run.
        header: the configuration: software, rig, sensor (``ideal`` or ``physical``),
            seed, start_deg, the hashes, and as dicts the ``arm``, ``target``, ``engine``
            and ``run`` settings and the ``sensor_description``.
        events: every request and its answer (numpy structured array; angles in rad,
            NaN where a rig does not know a value), as ``/events`` holds them.
        result: how the run ended (``status``, ``error``), ``None`` if incomplete.
        report: the run's :class:`coincide.Report` where it finished.
    """

    def __init__(self, path: PathLike) -> None:
        self.path = os.fspath(path)
        header, result, complete, columns = _native.recording(self.path)
        h = json.loads(header)
        for key in ("arm_json", "target_json", "engine_json", "run_json"):
            h[key[: -len("_json")]] = json.loads(h.pop(key))
        h["sensor_description"] = json.loads(h.pop("sensor_json"))
        self.header: dict = h
        self.complete: bool = complete
        self.events: np.ndarray = events_array(columns, _native.EVENT_FIELDS)
        self.result: Optional[dict] = None
        self.report: Optional[Report] = None
        if result is not None:
            r = json.loads(result)
            summary = json.loads(r.pop("summary_json") or "{}")
            r["outcome"] = json.loads(r.pop("outcome_json") or "{}")
            self.result = r
            if r["status"] == "ok" and summary:
                self.report = Report(summary, self.events)

    def __len__(self) -> int:
        return len(self.events)

    def __repr__(self) -> str:
        return f"Recording({self.path!r}, {len(self)} events, complete={self.complete})"

    def replay(self, tolerance_deg: float = 1e-9) -> Replay:
        """Feeds the recorded observations to the current engine and compares its requests
        with the recorded ones, rotations within ``tolerance_deg``."""
        raw = json.loads(_native.replay(self.path, float(tolerance_deg)))
        detail = {
            k: v for k, v in raw.items() if k not in ("status", "matched", "tolerance_deg")
        }
        return Replay(raw["status"], raw["matched"], raw["tolerance_deg"], detail, raw)
