"""The compiled half of coincide (crates/coincide-py). Its functions take the command
line's options as the command line takes them and return JSON text and numpy columns;
the package's Python modules turn those into classes. Errors are raised as
``coincide.BadInput`` and ``coincide.RunError``."""

from typing import Callable, Optional

import numpy as np
import numpy.typing as npt

#: The event columns' names in the recording's order, space-separated.
EVENT_FIELDS: str

def version() -> str:
    """The library's version, as ``coincide --version`` prints it."""

def poses_near_the_target(n: int) -> npt.NDArray[np.float64]:
    """``n`` poses near the built-in target's outline, an (n, 4) array of x, y, h (mm) and
    azimuth (deg): the poses the Rust bench ``backends/flux_per_pose`` times."""

def init(args: list[str]) -> tuple[str, dict[str, np.ndarray], str]:
    """``coincide init ARGS``: the report (JSON, as ``--format json``), its events
    (column name → array) and the notes the run wrote."""

def study(
    kind: str, args: list[str], progress: Optional[Callable[[int, int], object]] = None
) -> tuple[str, str, dict[str, object], str, float]:
    """``coincide study KIND ARGS`` (repeatability, sweep or tolerance), the GIL
    released: summary (JSON), summary (text), columns, the shard's file text (JSON
    Lines), wall time (s). ``progress(done, total)`` is called as runs finish."""

def merge(paths: list[str]) -> tuple[str, str, dict[str, object], str, float]:
    """``coincide study merge PATHS``: the shard files of one study merged; as
    :func:`study` returns, with no shard text."""

def sensor_settings(path: Optional[str] = None) -> str:
    """A sensor's settings file read, checked and calibrated (``None``: the reference
    sensor), as JSON."""

def sensor_curve(
    path: Optional[str], heights_mm: list[float], reflectance: float, backend_name: str
) -> str:
    """``coincide sensor curve``: flux, signal and trigger state vs height (JSON)."""

def sensor_edge(
    path: Optional[str],
    positions_mm: list[float],
    height_mm: float,
    dark: float,
    light: float,
    edge_angle_deg: float,
    emitter: str,
    backend_name: str,
) -> str:
    """``coincide sensor edge``: flux and trigger state across a straight edge (JSON)."""

def recording(path: str) -> tuple[str, Optional[str], bool, dict[str, np.ndarray]]:
    """A recording opened and checked: header (JSON), result (JSON, ``None`` where
    incomplete), whether it is complete, its events (columns)."""

def replay(path: str, tolerance_deg: float = 1e-9) -> str:
    """``coincide replay FILE``: the replay (JSON)."""

class FluxScene:
    """A sensor over a print, made ready once (backend, kernel tables, the artwork's
    outline): each :meth:`flux` then costs only the flux."""

    def __init__(
        self,
        path: Optional[str],
        backend_name: str,
        uniform: Optional[float] = None,
        artwork: Optional[str] = None,
        placement: Optional[str] = None,
        ink: str = "carbon-black",
        paper: str = "paper",
        surface: Optional[float] = None,
    ) -> None:
        """``path``: the sensor's settings (``None``: the reference sensor);
        ``uniform``: one reflectance everywhere, else ``artwork`` (``None``: the built-in
        target) printed in ``ink`` on ``paper``, the surface beyond it ``surface``
        (``None``: the paper's)."""

    def flux(self, poses: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """The flux (W) at each row of an (N, 4) array: x, y, h (mm), azimuth (deg)."""

    def time_rust_flux(self, n: int, repeats: int) -> list[float]:
        """Seconds the flux at ``n`` of the benches' poses takes in Rust alone, each of
        ``repeats`` times: the yardstick of the binding's own cost."""

    def signal(self, flux_w: list[float]) -> npt.NDArray[np.float64]:
        """The noiseless signal (V) of each flux (W)."""

    @property
    def thresholds_v(self) -> tuple[float, float]:
        """The calibrated thresholds (V): on, off."""

    @property
    def backend(self) -> str:
        """The backend in use: ``cpu``, ``gpu`` or ``reference``."""
