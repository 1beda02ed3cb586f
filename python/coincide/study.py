"""Monte Carlo studies of the simulated initialization: every run seeded by (study seed,
run index), so that shards computed anywhere merge into the study an unsharded run gives.

Each function takes the options of ``coincide study KIND`` by name (``_`` for ``-``:
``runs=1000``, ``spread=2.0``, ``missed_steps=0.01``, ``sensor_file="sensors/cny70.toml"``
...), with the same defaults, and returns a :class:`Study`.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from typing import Any, Callable, Mapping, Optional, Sequence, Union

import numpy as np

from . import _native
from ._args import flatten, joints_text, options, sensor_options
from ._errors import BadInput

__all__ = ["Study", "repeatability", "sweep", "tolerance", "merge"]

PathLike = Union[str, "os.PathLike[str]"]
Progress = Union[None, bool, Callable[[int, int], Any]]


class Study:
    """A study's runs and summary.

    Attributes:
        kind: ``repeatability``, ``sweep`` or ``tolerance``.
        columns: one numpy array per column, named as the CSV of ``coincide study ...
            --format csv`` names them (``run``, ``seed``, ``start_*_deg``, ``status``,
            ``error_x_um``, ``error_y_um``, ``*_half_steps``, ``contact``, the
            uncompensated and model-only columns...); NaN or ``""`` where a run has no
            value.
        summary: the summary as ``--format json`` prints it (a dict); ``summary_text``
            as the text report.
        shard: ``(i, n)``, the shard these runs are (``(0, 1)``: the whole study).
        wall_time_s: compute time (s).
    """

    def __init__(self, kind: str, out: tuple, shard: tuple = (0, 1)) -> None:
        summary, text, columns, shard_text, wall = out
        self.kind = kind
        self.summary: dict = json.loads(summary)
        self.summary_text: str = text
        self.columns: dict = {
            k: (np.asarray(v, dtype=object) if isinstance(v, list) else v)
            for k, v in columns.items()
        }
        self.shard = shard
        self.wall_time_s: float = wall
        self._shard_text = shard_text

    def __len__(self) -> int:
        return len(self.columns["run"])

    def __getitem__(self, column: str) -> np.ndarray:
        return self.columns[column]

    def __repr__(self) -> str:
        return f"Study({self.kind!r}, {len(self)} runs, shard {self.shard[0]}/{self.shard[1]})"

    def to_pandas(self) -> Any:
        """The runs as a pandas DataFrame, one row per run (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError(
                "Study.to_pandas needs pandas: pip install pandas (or coincide[pandas])"
            ) from None
        return pd.DataFrame({k: v for k, v in self.columns.items()})

    def save(self, directory: PathLike) -> str:
        """Writes the runs as a shard file (JSON Lines, as ``--shard I/N --out DIR``
        writes it) into ``directory``; returns its path. ``coincide study merge`` and
        :func:`merge` read it."""
        if not self._shard_text:
            raise BadInput("a merged study has no shard file; save its shards instead")
        os.makedirs(directory, exist_ok=True)
        i, n = self.shard
        path = os.path.join(os.fspath(directory), f"{self.kind}-shard-{i}-of-{n}.jsonl")
        tmp = path + ".partial"
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(self._shard_text)
        os.replace(tmp, path)
        return path


def _progress(progress: Progress, label: str) -> tuple:
    """A callback and a closer: ``progress`` itself, a tqdm bar (``None`` with tqdm
    installed and standard error a terminal, or ``True``), or nothing."""
    if callable(progress):
        return progress, lambda: None
    if progress is False:
        return None, lambda: None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None, lambda: None
    if progress is None and not sys.stderr.isatty():
        return None, lambda: None
    bar = tqdm(total=0, desc=label, unit="run")

    def update(done: int, total: int) -> None:
        bar.total = total
        bar.n = done
        bar.refresh()

    return update, bar.close


def _run(kind: str, shard: Optional[Sequence[int]], progress: Progress, keywords: dict) -> Study:
    for key in ("start", "start_uncertainty"):
        if key in keywords:
            keywords[key] = joints_text(keywords[key])
    sensor = keywords.pop("sensor", None)
    args = flatten(options(keywords), options(sensor_options(sensor)))
    s = (0, 1)
    if shard is not None:
        try:
            i, n = shard
        except (TypeError, ValueError):
            raise BadInput(f"shard = {shard!r}: give (i, n), shard i of n, i from 0") from None
        args += ["--shard", f"{i}/{n}"]
        s = (i, n)
    callback, close = _progress(progress, f"study {kind}")
    try:
        out = _native.study(kind, args, callback)
    finally:
        close()
    return Study(kind, out, s)


def repeatability(
    runs: int = 100,
    spread: float = 2.0,
    seed: int = 1,
    *,
    shard: Optional[Sequence[int]] = None,
    progress: Progress = None,
    **options_: Any,
) -> Study:
    """``runs`` initializations on the simulated rig from start poses drawn within
    ± ``spread`` (deg, per joint) of the nominal start, each after a random travel: the
    spread of the final wrist error and of the joint error.

    ``shard=(i, n)`` computes only shard i of n; ``progress`` is a callback
    ``(done, total)``, ``False`` for none, or (default) a tqdm bar where tqdm is
    installed and standard error is a terminal."""
    return _run("repeatability", shard, progress, dict(runs=runs, spread=spread, seed=seed, **options_))


def sweep(
    param: str,
    values: Union[str, Sequence[float]],
    runs: int = 5,
    spread: float = 1.0,
    seed: int = 1,
    *,
    shard: Optional[Sequence[int]] = None,
    progress: Progress = None,
    **options_: Any,
) -> Study:
    """The final wrist error vs one parameter (``param``, as ``coincide study sweep
    --param`` names them), ``runs`` simulated runs per value. ``values`` is
    ``"FROM:TO:STEP"`` or ``(from, to, step)``."""
    if not isinstance(values, str):
        try:
            lo, hi, step = values
        except (TypeError, ValueError):
            raise BadInput(f"values = {values!r}: give 'FROM:TO:STEP' or (from, to, step)") from None
        from ._args import number_text

        values = ":".join(number_text(v) for v in (lo, hi, step))
    return _run(
        "sweep",
        shard,
        progress,
        dict(param=param, values=values, runs=runs, spread=spread, seed=seed, **options_),
    )


def tolerance(
    runs: int = 100,
    seed: int = 1,
    *,
    shard: Optional[Sequence[int]] = None,
    progress: Progress = None,
    **options_: Any,
) -> Study:
    """Initializations from true starts drawn over the start region, the engine told only
    the region: success rate, failures, contacts with the surface, the lowest face
    height. ``grid=N`` maps success over two of the region's dimensions instead."""
    if options_.get("grid") is not None:
        return _run("tolerance", shard, progress, dict(seed=seed, **options_))
    return _run("tolerance", shard, progress, dict(runs=runs, seed=seed, **options_))


def merge(*shards: Union[Study, PathLike]) -> Study:
    """The shards of one study (:class:`Study` objects from ``shard=(i, n)``, shard files,
    or folders holding them) merged into the study an unsharded run gives. Refuses shards
    of different studies, and missing or repeated shards (:class:`coincide.BadInput`)."""
    if len(shards) == 1 and isinstance(shards[0], (list, tuple)):
        shards = tuple(shards[0])
    with tempfile.TemporaryDirectory(prefix="coincide-merge-") as tmp:
        paths = []
        for k, s in enumerate(shards):
            if isinstance(s, Study):
                d = os.path.join(tmp, str(k))
                paths.append(s.save(d))
            else:
                paths.append(os.fspath(s))
        out = _native.merge(paths)
        kind = next((s.kind for s in shards if isinstance(s, Study)), None) or _kind_of(paths)
    return Study(kind, out)


def _kind_of(paths: Sequence[str]) -> str:
    """The study the (merged, so valid) shard files hold, from the first one's header."""
    import glob

    for p in paths:
        files = [p] if os.path.isfile(p) else sorted(glob.glob(os.path.join(p, "*.jsonl")))
        for f in files:
            with open(f, encoding="utf-8") as fh:
                return str(json.loads(fh.readline())["spec"]["study"])
    return "study"
