"""Parameter grids of a lookup table (asymmetry x log-spaced out-of-plane amplitude).

A :class:`Grid` is one model *family* -- the xyz-model at one wavenumber k, or the
kappa-model -- and the two axes it is tabulated over: the asymmetry (B or kappa0) and
the out-of-plane amplitude (alpha or tau). A LUT may hold several families.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterator, Sequence

import numpy as np

#: asymmetry and out-of-plane parameter names of each model
MODEL_PARAMETERS = {"xyz": ("B", "alpha"), "kappa": ("kappa0", "tau")}

#: parameter ranges of the default LUT (those of Ren & Bloomfield-Gadêlha)
DEFAULT_RANGES = {"B": (0.0, 0.5), "alpha": (1e-3, 1.0), "kappa0": (0.0, 0.6), "tau": (1e-3, 20.0)}


def k_label(k: float) -> str:
    """``2*pi`` -> ``"2pi"``; a k that is not a multiple of pi is written as a number."""
    m = k / math.pi
    if abs(m - round(m)) < 1e-9 and round(m) > 0:
        return "pi" if round(m) == 1 else f"{round(m)}pi"
    return f"{k:.6g}"


def parse_k(text: str) -> float:
    """``"pi"``, ``"2pi"``, ``"3*pi"`` or a number -> k (1/L)."""
    s = str(text).strip().lower().replace("*", "").replace(" ", "")
    if s.endswith("pi"):
        head = s[:-2]
        return (float(head) if head else 1.0) * math.pi
    try:
        return float(s)
    except ValueError:
        raise ValueError(f"k must be pi, 2pi, 3pi or a number, got {text!r}") from None


def parse_axis(text: str) -> np.ndarray:
    """Parse an axis specification.

    ``"start:stop:n"`` (linear, n points including both ends), ``"start:stop:n:log"``
    (log-spaced), a comma-separated list ``"0,0.1,0.3"`` or a single number.
    """
    s = str(text).strip()
    try:
        if ":" in s:
            parts = s.split(":")
            if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] not in ("log", "lin")):
                raise ValueError
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1:
                raise ValueError
            if len(parts) == 4 and parts[3] == "log":
                if lo <= 0 or hi <= 0:
                    raise ValueError(f"log-spaced axis {text!r} needs positive ends")
                return np.geomspace(lo, hi, n)
            return np.linspace(lo, hi, n)
        return np.array([float(v) for v in s.split(",") if v.strip()])
    except ValueError as exc:
        msg = str(exc) or "expected start:stop:n[:log] or a comma-separated list"
        raise ValueError(f"cannot parse axis {text!r}: {msg}") from None


def _axis(values, name: str) -> np.ndarray:
    a = np.atleast_1d(np.asarray(values, dtype=float))
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name}: need a non-empty 1-d list of values")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: values must be finite")
    if a.size > 1 and not np.all(np.diff(a) > 0):
        raise ValueError(f"{name}: values must be strictly increasing")
    return a


@dataclass
class Grid:
    """One model family and its tabulation axes.

    Parameters
    ----------
    model : {"xyz", "kappa"}
        Waveform model (xyz or kappa).
    k : float
        Wavenumber (1/L) of the xyz-model (pi, 2pi or 3pi in the paper); the kappa-model
        uses 2pi (the paper's main case) and the value is recorded.
    B, alpha : array_like
        xyz-model asymmetry (dimensionless) and out-of-plane amplitude (dimensionless).
    kappa0, tau : array_like
        kappa-model curvature bias (1/L) and torsion (1/L).
    length_convention : {"arclength", "zeta"}
        xyz-model cut of the flagellum (unit arclength or zeta in [0, 1]); recorded in the table.

    Examples
    --------
    >>> g = Grid(model="xyz", k=2*np.pi, B=np.linspace(0, .5, 11), alpha=np.geomspace(1e-3, 1, 25))
    >>> len(g)
    275
    """

    model: str = "xyz"
    k: float = 2 * math.pi
    B: Sequence[float] | np.ndarray | None = None
    alpha: Sequence[float] | np.ndarray | None = None
    kappa0: Sequence[float] | np.ndarray | None = None
    tau: Sequence[float] | np.ndarray | None = None
    length_convention: str = "arclength"
    asymmetry: np.ndarray = field(init=False, repr=False)
    out_of_plane: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.model not in MODEL_PARAMETERS:
            raise ValueError(f"model must be one of {sorted(MODEL_PARAMETERS)}, got {self.model!r}")
        a_name, o_name = MODEL_PARAMETERS[self.model]
        other = [n for m, names in MODEL_PARAMETERS.items() if m != self.model for n in names]
        for n in other:
            if getattr(self, n) is not None:
                raise ValueError(f"{n} is not a parameter of the {self.model}-model (it has {a_name}, {o_name})")
        a = getattr(self, a_name)
        o = getattr(self, o_name)
        lo, hi = DEFAULT_RANGES[a_name]
        self.asymmetry = _axis(a if a is not None else np.linspace(lo, hi, 11), a_name)
        lo, hi = DEFAULT_RANGES[o_name]
        self.out_of_plane = _axis(o if o is not None else np.geomspace(lo, hi, 25), o_name)
        if np.any(self.asymmetry < 0):
            raise ValueError(f"{a_name}: the table covers asymmetry >= 0 (negative values are the mirror image)")
        if np.any(self.out_of_plane <= 0):
            raise ValueError(f"{o_name}: out-of-plane values must be > 0 (the table is log-spaced in it)")
        if self.length_convention not in ("arclength", "zeta"):
            raise ValueError("length_convention must be 'arclength' or 'zeta'")
        self.k = float(self.k)
        setattr(self, a_name, self.asymmetry)
        setattr(self, o_name, self.out_of_plane)

    # ------------------------------------------------------------------
    @property
    def asymmetry_name(self) -> str:
        return MODEL_PARAMETERS[self.model][0]

    @property
    def out_of_plane_name(self) -> str:
        return MODEL_PARAMETERS[self.model][1]

    @property
    def family(self) -> str:
        """Family label used in tables and results: ``"xyz-k2pi"`` or ``"kappa"``."""
        return f"xyz-k{k_label(self.k)}" if self.model == "xyz" else "kappa"

    def __len__(self) -> int:
        return self.asymmetry.size * self.out_of_plane.size

    def points(self) -> Iterator[dict]:
        """Every grid point as a JSON-able dict (the task handed to a worker)."""
        for i, a in enumerate(self.asymmetry):
            for j, o in enumerate(self.out_of_plane):
                yield {"family": self.family, "model": self.model, "k": self.k,
                       "i_asym": i, "i_oop": j, "asymmetry": float(a), "out_of_plane": float(o),
                       "length_convention": self.length_convention}

    def to_dict(self) -> dict:
        """JSON-able description (stored in the LUT metadata)."""
        return {"family": self.family, "model": self.model, "k": self.k,
                "asymmetry_name": self.asymmetry_name, "out_of_plane_name": self.out_of_plane_name,
                "asymmetry": self.asymmetry.tolist(), "out_of_plane": self.out_of_plane.tolist(),
                "length_convention": self.length_convention}

    @classmethod
    def from_dict(cls, d: dict) -> "Grid":
        a_name, o_name = MODEL_PARAMETERS[d["model"]]
        return cls(model=d["model"], k=d["k"], length_convention=d.get("length_convention", "arclength"),
                   **{a_name: d["asymmetry"], o_name: d["out_of_plane"]})


def as_grids(grid: "Grid | Sequence[Grid]") -> list[Grid]:
    """A Grid or a list of Grids -> list, checking that family labels are unique."""
    grids = [grid] if isinstance(grid, Grid) else list(grid)
    if not grids:
        raise ValueError("no grid given")
    fams = [g.family for g in grids]
    if len(set(fams)) != len(fams):
        raise ValueError(f"duplicate model families in the grid list: {fams}")
    return grids


def default_grids(n_asymmetry: int = 11, n_out_of_plane: int = 25) -> list[Grid]:
    """The families of the bundled default LUT: xyz k = pi, 2pi, 3pi and the kappa-model (the paper's ranges)."""
    B = np.linspace(*DEFAULT_RANGES["B"], n_asymmetry)
    alpha = np.geomspace(*DEFAULT_RANGES["alpha"], n_out_of_plane)
    kappa0 = np.linspace(*DEFAULT_RANGES["kappa0"], n_asymmetry)
    tau = np.geomspace(*DEFAULT_RANGES["tau"], n_out_of_plane)
    return [Grid("xyz", k=m * math.pi, B=B, alpha=alpha) for m in (1, 2, 3)] + [Grid("kappa", kappa0=kappa0, tau=tau)]
