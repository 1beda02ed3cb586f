"""Keywords to command-line options: every keyword is the option of the same name
(``trigger_height=9`` is ``--trigger-height 9``), so it means what the option means, with
the same default, and is refused with the same message."""

from __future__ import annotations

import math
import numbers
import os
from typing import Any, Iterable, Mapping, Sequence

JOINTS = ("waist", "shoulder", "elbow")


def joints_text(value: Any) -> Any:
    """A pose as ``waist=DEG,shoulder=DEG,elbow=DEG``: from three numbers (waist,
    shoulder, elbow), a mapping with any of those keys, a :class:`coincide.Pose`, or text
    as the command line takes it. Anything else is passed on as it is, for the option's
    own refusal."""
    if value is None or isinstance(value, str):
        return value
    if hasattr(value, "waist_deg"):
        value = (value.waist_deg, value.shoulder_deg, value.elbow_deg)
    if isinstance(value, Mapping):
        return ",".join(f"{k}={number_text(v)}" for k, v in value.items())
    if isinstance(value, Sequence) or hasattr(value, "__array__"):
        items = list(value)
        if len(items) == 3:
            return ",".join(f"{j}={number_text(v)}" for j, v in zip(JOINTS, items))
    return value


def number_text(v: Any) -> str:
    """A number as the command line reads it back exactly (``repr`` of a float; NaN and
    infinities as Rust spells them)."""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        f = float(v)
        if math.isnan(f):
            return "NaN"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(f)
    return str(v)


def value_text(v: Any) -> str:
    if isinstance(v, (str, os.PathLike)):
        return os.fspath(v)
    if isinstance(v, (list, tuple)) and all(isinstance(x, numbers.Real) for x in v):
        return ",".join(number_text(x) for x in v)
    return number_text(v)


def options(keywords: Mapping[str, Any]) -> list[str]:
    """The command line of ``keywords``: ``None`` and ``False`` leave an option out,
    ``True`` gives a flag, anything else ``--name VALUE``."""
    args: list[str] = []
    for key, v in keywords.items():
        if v is None or v is False:
            continue
        flag = "--" + key.replace("_", "-")
        if v is True:
            args.append(flag)
        else:
            args.extend([flag, value_text(v)])
    return args


def sensor_options(sensor: Any) -> dict[str, Any]:
    """``sensor=``: ``None`` (the default: physical, the reference sensor), ``"physical"``
    or ``"ideal"``, a :class:`coincide.Sensor`, or the path of a sensor's settings."""
    if sensor is None:
        return {}
    if isinstance(sensor, str) and sensor in ("physical", "ideal"):
        return {"sensor": sensor}
    path = getattr(sensor, "path", sensor)
    if path is None:
        return {}
    return {"sensor_file": path}


def flatten(*parts: Iterable[str]) -> list[str]:
    return [a for p in parts for a in p]
