"""Unit names and conversion factors for importers (lengths to um, times to s)."""
from __future__ import annotations

import re

#: Length unit name -> micrometres per unit. ``px`` needs a pixel size (see :func:`length_factor`).
LENGTH_UM = {
    "um": 1.0, "µm": 1.0, "μm": 1.0, "micron": 1.0, "microns": 1.0, "micrometer": 1.0, "micrometre": 1.0,
    "nm": 1e-3, "nanometer": 1e-3, "nanometre": 1e-3,
    "mm": 1e3, "millimeter": 1e3, "millimetre": 1e3,
    "cm": 1e4, "m": 1e6, "meter": 1e6, "metre": 1e6,
}
PIXEL_NAMES = {"px", "pixel", "pixels", "pix"}
#: Time unit name -> seconds per unit (``frame`` needs fps).
TIME_S = {"s": 1.0, "sec": 1.0, "second": 1.0, "seconds": 1.0, "ms": 1e-3, "msec": 1e-3,
          "us": 1e-6, "µs": 1e-6, "min": 60.0, "minute": 60.0, "minutes": 60.0}
FRAME_NAMES = {"frame", "frames"}


def normalise_unit(name: str | None) -> str | None:
    """Lower-case, strip brackets/blanks: ``"[µm]"`` -> ``"µm"``; empty -> None."""
    if name is None:
        return None
    s = str(name).strip().strip("[]()").strip().lower()
    return s or None


def is_length_unit(name: str | None) -> bool:
    u = normalise_unit(name)
    return u in LENGTH_UM or u in PIXEL_NAMES


def length_factor(unit: str | None, pixel_size_um: float | None = None, *, where: str = "") -> float:
    """Micrometres per ``unit`` (``None`` means um).

    Raises
    ------
    ValueError
        Unknown unit, or ``px`` without ``pixel_size_um``.
    """
    u = normalise_unit(unit)
    if u is None:
        return 1.0
    if u in LENGTH_UM:
        return LENGTH_UM[u]
    if u in PIXEL_NAMES:
        if pixel_size_um is None or not pixel_size_um > 0:
            raise ValueError(f"{where}positions are in pixels: give the pixel size (pixel_size_um=..., "
                             f"CLI --pixel-size-um)")
        return float(pixel_size_um)
    raise ValueError(f"{where}unknown length unit {unit!r} (known: um, nm, mm, cm, m, px)")


def time_factor(unit: str | None, fps: float | None = None, *, where: str = "") -> float:
    """Seconds per ``unit`` (``None`` means s); ``frame`` uses ``1/fps``."""
    u = normalise_unit(unit)
    if u is None:
        return 1.0
    if u in TIME_S:
        return TIME_S[u]
    if u in FRAME_NAMES:
        if fps is None or not fps > 0:
            raise ValueError(f"{where}time is in frames: give the frame rate (fps=..., CLI --fps)")
        return 1.0 / float(fps)
    raise ValueError(f"{where}unknown time unit {unit!r} (known: s, ms, min, frame)")


_HEADER_UNIT = re.compile(r"^(?P<name>.*?)\s*[\[(](?P<unit>[^\])]+)[\])]\s*$")


def split_header_unit(header: str) -> tuple[str, str | None]:
    """``"PosX (mm)"`` -> ``("PosX", "mm")``; ``"x [µm]"`` -> ``("x", "µm")``; no unit -> ``(header, None)``."""
    m = _HEADER_UNIT.match(str(header))
    if m and (is_length_unit(m.group("unit")) or normalise_unit(m.group("unit")) in TIME_S | dict.fromkeys(FRAME_NAMES)):
        return m.group("name").strip(), normalise_unit(m.group("unit"))
    return str(header).strip(), None
