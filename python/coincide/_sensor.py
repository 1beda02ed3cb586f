"""The physical sensor on its own: its settings, its height curve over a uniform
surface, its response across a straight edge, and the flux at any poses over print."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any, Optional, Sequence, Union

import numpy as np

from . import _native
from ._errors import BadInput

PathLike = Union[str, "os.PathLike[str]"]


def _floats(name: str, values: Any) -> list:
    try:
        a = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise BadInput(f"{name}: {e}; give numbers", kind="type", name=name) from None
    return [float(v) for v in np.atleast_1d(a).ravel()]


def _float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise BadInput(
            f"{name} = {value!r}: must be a number", kind="type", name=name, value=repr(value)
        )
    return float(value)


@dataclass(frozen=True)
class Curve:
    """Flux, signal and trigger state vs face height over a uniform surface
    (``coincide sensor curve``). Arrays have one value per height."""

    reflectance: float
    height_mm: np.ndarray
    flux_w: np.ndarray
    signal_v: np.ndarray
    fired: np.ndarray
    v_on: float
    v_off: float
    #: The detection window (near, far, mm), ``None`` where the surface never fires.
    window_mm: Optional[tuple]
    backend: str
    raw: dict

    def to_dict(self) -> dict:
        """As ``coincide sensor curve --format json`` prints it."""
        return json.loads(json.dumps(self.raw))


@dataclass(frozen=True)
class Edge:
    """Flux and trigger state as the package crosses a straight dark/light edge through
    the origin (``coincide sensor edge``), positions along the baseline, dark side
    negative."""

    position_mm: np.ndarray
    flux_w: np.ndarray
    fired: np.ndarray
    fired_light_to_dark: np.ndarray
    #: Where the trigger switches (mm): travelling dark to light, and back.
    dark_to_light_mm: Optional[float]
    light_to_dark_mm: Optional[float]
    v_on: float
    v_off: float
    backend: str
    raw: dict

    def to_dict(self) -> dict:
        """As ``coincide sensor edge --format json`` prints it."""
        return json.loads(json.dumps(self.raw))


class Sensor:
    """A physical sensor: the reference sensor, or one from its settings file (TOML, as
    ``coincide sensor config`` writes it; presets in sensors/). It is calibrated as every
    run calibrates it (to fire at its calibration height over paper)."""

    def __init__(self, path: Optional[PathLike] = None) -> None:
        self.path: Optional[str] = None if path is None else os.fspath(path)
        #: The settings, checked (as ``coincide sensor config`` prints them, as a dict).
        self.settings: dict = json.loads(_native.sensor_settings(self.path))
        self._scenes: dict = {}

    @classmethod
    def reference(cls) -> "Sensor":
        """The reference sensor (``sensors/`` documents it; the default everywhere)."""
        return cls(None)

    @classmethod
    def from_file(cls, path: PathLike) -> "Sensor":
        """A sensor from its settings file (TOML). Raises :class:`BadInput` for a file
        that does not load."""
        return cls(path)

    def __repr__(self) -> str:
        return f"Sensor({self.path!r})" if self.path else "Sensor.reference()"

    def curve(
        self, heights: Any, reflectance: float = 0.85, backend: str = "reference"
    ) -> Curve:
        """The flux, signal and trigger state at each face height (mm) over a uniform
        surface of diffuse reflectance ``reflectance``, coming down from above."""
        raw = json.loads(
            _native.sensor_curve(
                self.path, _floats("heights", heights), _float("reflectance", reflectance), backend
            )
        )
        pts = raw["points"]
        w = raw["window_mm"]
        return Curve(
            reflectance=raw["reflectance"],
            height_mm=np.array([p["height_mm"] for p in pts]),
            flux_w=np.array([p["flux_w"] for p in pts]),
            signal_v=np.array([p["signal_v"] for p in pts]),
            fired=np.array([p["fired"] for p in pts], dtype=bool),
            v_on=raw["v_on"],
            v_off=raw["v_off"],
            window_mm=None if w is None else (w[0], w[1]),
            backend=raw["backend"]["name"],
            raw=raw,
        )

    def edge(
        self,
        positions: Any,
        height: float = 8.0,
        dark: float = 0.05,
        light: float = 0.85,
        edge_angle: float = 0.0,
        emitter: str = "light",
        backend: str = "reference",
    ) -> Edge:
        """The flux and trigger state at each package-centre position (mm along the
        baseline, the dark side negative) across a straight edge at face height
        ``height`` (mm), the edge ``edge_angle`` (deg) from perpendicular to the
        baseline, the emitter on the ``light`` or ``dark`` side. ``backend`` defaults to the
        f64 reference, as ``coincide sensor edge``'s does."""
        raw = json.loads(
            _native.sensor_edge(
                self.path,
                _floats("positions", positions),
                _float("height", height),
                _float("dark", dark),
                _float("light", light),
                _float("edge_angle", edge_angle),
                str(emitter),
                backend,
            )
        )
        pts = raw["points"]
        sw = raw["switch_mm"]
        return Edge(
            position_mm=np.array([p["position_mm"] for p in pts]),
            flux_w=np.array([p["flux_w"] for p in pts]),
            fired=np.array([p["fired"] for p in pts], dtype=bool),
            fired_light_to_dark=np.array([p["fired_light_to_dark"] for p in pts], dtype=bool),
            dark_to_light_mm=sw["dark_to_light"],
            light_to_dark_mm=sw["light_to_dark"],
            v_on=raw["v_on"],
            v_off=raw["v_off"],
            backend=raw["backend"]["name"],
            raw=raw,
        )

    def scene(
        self,
        artwork: Optional[PathLike] = None,
        backend: str = "auto",
        *,
        reflectance: Optional[float] = None,
        placement: Optional[PathLike] = None,
        ink: str = "carbon-black",
        paper: str = "paper",
        surface: Optional[float] = None,
    ) -> Any:
        """The sensor over a print, made ready once (kernel tables, the artwork's
        outline): the object :meth:`flux` keeps for the same arguments."""
        key = (
            None if artwork is None else os.fspath(artwork),
            backend,
            reflectance,
            None if placement is None else os.fspath(placement),
            ink,
            paper,
            surface,
        )
        scene = self._scenes.get(key)
        if scene is None:
            scene = _native.FluxScene(
                self.path,
                backend,
                uniform=None if reflectance is None else _float("reflectance", reflectance),
                artwork=key[0],
                placement=key[3],
                ink=ink,
                paper=paper,
                surface=None if surface is None else _float("surface", surface),
            )
            self._scenes[key] = scene
        return scene

    def flux(
        self,
        poses: Any,
        artwork: Optional[PathLike] = None,
        backend: str = "auto",
        **print_: Any,
    ) -> np.ndarray:
        """The flux (W) at each pose, vectorised: ``poses`` is an (N, 4) array of x, y
        (mm, the work surface's frame, the target's as ``coincide target render`` places
        it), h (mm, the face's height) and the baseline's azimuth (deg, counter-clockwise
        from x). Over ``artwork`` (a grey-level PNG placed by its placement file; default:
        the built-in T at 300 dpi, carbon black on paper 0.85, the surface beyond it the
        paper's), or over a uniform surface with ``reflectance=``. The print is made ready
        on the first call and kept; the GIL is released and the ``cpu`` backend uses every
        core.

        Keywords ``reflectance``, ``placement``, ``ink``, ``paper``, ``surface`` choose the
        print (see :meth:`scene`)."""
        unknown = sorted(set(print_) - {"reflectance", "placement", "ink", "paper", "surface"})
        if unknown:
            raise BadInput(
                f"Sensor.flux: unknown keyword {unknown[0]!r}; the print is chosen by "
                "artwork, reflectance, placement, ink, paper and surface",
                kind="conflict",
            )
        try:
            a = np.ascontiguousarray(poses, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise BadInput(f"poses: {e}; give an (N, 4) array of numbers", kind="type") from None
        if a.ndim != 2 or a.shape[1] != 4:
            raise BadInput(
                f"poses: an array of shape {a.shape}; give shape (N, 4): x, y, h (mm), azimuth (deg)",
                kind="type",
            )
        return self.scene(artwork, backend, **print_).flux(a)

    def signal(self, flux_w: Any, **scene: Any) -> np.ndarray:
        """The noiseless signal (V) of each flux (W)."""
        return self.scene(**scene).signal(_floats("flux_w", flux_w))

    def thresholds_v(self) -> tuple:
        """The calibrated trigger thresholds (V): on, off."""
        return self.scene().thresholds_v
