"""Head geometry and the nearest-neighbour discretisation (Gallagher & Smith 2018).

Dimensionless lengths (flagellum length 1).  The head is an ellipsoid centred at the body-frame
origin x0 = 0; the flagellum is attached where the +ξ3 axis leaves the head surface.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

__all__ = ["Head", "HEAD_PRESETS", "species_key", "Discretisation", "CoarseQuadratureWarning", "cube_sphere",
           "nearest_neighbour_matrix", "check_ownership", "flagellum_parameters", "flagellum_cells"]


#: Head grids: ``"equiangular"`` (face points uniform in the face angles θ ∈ [−π/4, π/4]²) or
#: ``"cube"`` (uniform in the cube coordinates u ∈ [−1, 1]², as the Gallagher–Smith NEAREST code).
HEAD_GRIDS = ("equiangular", "cube")


def cube_sphere(n: int, grid: str = "equiangular") -> tuple[np.ndarray, np.ndarray]:
    """Unit-sphere points by projecting a grid on the cube's six faces onto the sphere.

    Parameters
    ----------
    n : int
        Points per face edge; 6·n² points in total (cell centres, so no point is shared by two
        faces).
    grid : {"equiangular", "cube"}
        ``"equiangular"``: cell centres uniform in the face angles θ ∈ [−π/4, π/4]² (u = tan θ);
        ``"cube"``: cell centres uniform in the cube coordinates u ∈ [−1, 1]², i.e.
        u = −1 + (2i + 1)/n (the NEAREST code's grid).

    Returns
    -------
    points : (6n², 3) array
        Unit vectors.
    jacobians : (6n², 3, 2) array
        ∂p/∂(c1, c2) of the map from the face coordinates (angles for ``"equiangular"``, cube
        coordinates for ``"cube"``) to the sphere, at each point (for exact surface-area
        elements of the scaled ellipsoid).
    """
    if n < 1:
        raise ValueError(f"cube_sphere needs n >= 1, got {n}")
    if grid not in HEAD_GRIDS:
        raise ValueError(f"cube_sphere grid must be one of {HEAD_GRIDS}, got {grid!r}")
    if grid == "equiangular":
        theta = (np.arange(n) + 0.5) / n * (np.pi / 2) - np.pi / 4
        th1, th2 = np.meshgrid(theta, theta, indexing="ij")
        u, v = np.tan(th1).ravel(), np.tan(th2).ravel()
        du, dv = 1.0 / np.cos(th1).ravel() ** 2, 1.0 / np.cos(th2).ravel() ** 2
    else:
        c1 = -1.0 + (2 * np.arange(n) + 1.0) / n
        g1, g2 = np.meshgrid(c1, c1, indexing="ij")
        u, v = g1.ravel(), g2.ravel()
        du = dv = np.ones_like(u)
    one = np.ones_like(u)
    pts, jacs = [], []
    # each face: cube point c = e_normal + u e_a + v e_b
    for axis in range(3):
        for sign in (1.0, -1.0):
            a, b = [(1, 2), (2, 0), (0, 1)][axis]
            c = np.zeros((u.size, 3))
            c[:, axis] = sign * one
            c[:, a] = u
            c[:, b] = sign * v  # keep each face's (u, v) orientation right-handed outwards
            cu = np.zeros_like(c)
            cu[:, a] = du
            cv = np.zeros_like(c)
            cv[:, b] = sign * dv
            norm = np.linalg.norm(c, axis=1, keepdims=True)
            p = c / norm
            proj = lambda w: (w - p * np.sum(p * w, axis=1, keepdims=True)) / norm  # noqa: E731
            pts.append(p)
            jacs.append(np.stack([proj(cu), proj(cv)], axis=-1))
    return np.concatenate(pts), np.concatenate(jacs)


#: Head presets: semi-axes [µm] along ξ1 (beat plane), ξ2 and ξ3 (long axis) and the flagellum
#: length [µm] they are scaled by (docs/simulator.md gives the sources).
HEAD_PRESETS: dict[str, dict] = {
    "human": {"semi_axes_um": (1.6, 1.0, 2.0), "flagellum_length_um": 45.0,
              "source": "Gallagher & Smith (2018) NEAREST sperm model (ConvSperm.m): head semi-axes "
                        "2.0, 1.6, 1.0 um, flagellum 45 um; a flattened ellipsoid 4.0 x 3.2 x 2.0 um, "
                        "inside the WHO range of head length 4-5 um and width 2.5-3.5 um"},
    "sea_urchin": {"semi_axes_um": (0.5, 0.5, 2.0), "flagellum_length_um": 42.0,
                   "source": "representative regular-echinoid sperm: conical head about 4 um long with "
                             "length:width about 4:1 (regular echinoids 3.4-5.3:1, Hudson et al. 2015, "
                             "Invertebr. Biol. 134:1) as an axisymmetric prolate spheroid; flagellum "
                             "about 40-45 um (Arbacia, Strongylocentrotus)"},
}

_SPECIES_ALIASES = {"sea urchin": "sea_urchin", "sea-urchin": "sea_urchin", "urchin": "sea_urchin",
                    "homo sapiens": "human"}


def species_key(name: str) -> str:
    """Normalised preset key of a species name (``"Sea urchin"`` -> ``"sea_urchin"``)."""
    k = " ".join(str(name).strip().lower().split())
    return _SPECIES_ALIASES.get(k, k.replace(" ", "_").replace("-", "_"))


@dataclass(frozen=True)
class Head:
    """Ellipsoidal sperm head.

    Parameters
    ----------
    a1, a2, a3 : float
        Semi-axes [flagellum lengths] along ξ1 (beat plane), ξ2 and ξ3 (long axis).  Defaults are
        the human head of the Gallagher–Smith code: 1.6, 1.0 and 2.0 µm for a 45 µm flagellum.
    orientation : scipy Rotation or None
        Rotation of the ellipsoid about its centre relative to the body frame (None: semi-axes
        along ξ1, ξ2, ξ3).  The flagellum junction stays on the ξ3 axis, where it leaves the
        surface.
    species : str or None
        Preset this head was made from (:meth:`preset`), recorded in metadata; None: not stated.

    Examples
    --------
    >>> Head.preset("sea_urchin").semi_axes * 42.0   # back to um
    array([0.5, 0.5, 2. ])
    """

    a1: float = 1.6 / 45
    a2: float = 1.0 / 45
    a3: float = 2.0 / 45
    orientation: Rotation | None = field(default=None, compare=False)
    species: str | None = None

    @classmethod
    def preset(cls, name: str) -> "Head":
        """The head of a species preset (:data:`HEAD_PRESETS`: ``"human"``, ``"sea_urchin"``),
        semi-axes in flagellum lengths."""
        key = species_key(name)
        if key not in HEAD_PRESETS:
            raise ValueError(f"no head preset {name!r}; presets: {', '.join(HEAD_PRESETS)} "
                             "(or Head.from_um(a1, a2, a3, flagellum_length_um))")
        p = HEAD_PRESETS[key]
        a1, a2, a3 = p["semi_axes_um"]
        return cls.from_um(a1, a2, a3, flagellum_length_um=p["flagellum_length_um"], species=key)

    @classmethod
    def from_um(cls, a1_um: float, a2_um: float, a3_um: float, flagellum_length_um: float,
                species: str | None = None) -> "Head":
        """A head from semi-axes [µm] and the flagellum length [µm] (the simulator's unit)."""
        L = float(flagellum_length_um)
        if not (np.isfinite(L) and L > 0):
            raise ValueError(f"flagellum_length_um must be positive and finite, got {flagellum_length_um}")
        return cls(a1_um / L, a2_um / L, a3_um / L, species=species)

    @property
    def length_ratio(self) -> float:
        """Head length (2 a3, along the long axis) over the flagellum length."""
        return 2.0 * self.a3

    def __post_init__(self):
        for name in ("a1", "a2", "a3"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"Head semi-axis {name} must be positive and finite, got {v}")

    @property
    def semi_axes(self) -> np.ndarray:
        return np.array([self.a1, self.a2, self.a3])

    @property
    def junction(self) -> np.ndarray:
        """Body-frame point (0, 0, c) where the +ξ3 axis leaves the head surface [L]."""
        e3 = np.array([0.0, 0.0, 1.0])
        local = e3 if self.orientation is None else self.orientation.inv().apply(e3)
        c = 1.0 / np.sqrt(np.sum((local / self.semi_axes) ** 2))
        return np.array([0.0, 0.0, c])

    def surface(self, n: int, grid: str = "equiangular") -> tuple[np.ndarray, np.ndarray]:
        """Surface points and their area weights.

        Parameters
        ----------
        n : int
            Cube-sphere resolution: 6·n² points.
        grid : {"equiangular", "cube"}
            Face grid of :func:`cube_sphere`.

        Returns
        -------
        points : (6n², 3) array
            Body-frame surface points [L].
        weights : (6n²,) array
            Surface-area element of each point's cell [L²] (midpoint rule in the face
            coordinates; they sum to the ellipsoid area with O(n⁻²) error).
        """
        p, J = cube_sphere(n, grid)
        D = self.semi_axes
        X = p * D
        dX = J * D[None, :, None]
        h = (np.pi / 2 / n) ** 2 if grid == "equiangular" else (2.0 / n) ** 2
        w = np.linalg.norm(np.cross(dX[:, :, 0], dX[:, :, 1]), axis=1) * h
        if self.orientation is not None:
            X = self.orientation.apply(X)
        return X, w

    def area(self) -> float:
        """Exact surface area 4π a1 a2 a3 R_G(a1⁻², a2⁻², a3⁻²) [L²] (DLMF 19.33.1)."""
        x, y, z = 1.0 / self.semi_axes**2
        return float(4 * np.pi * self.a1 * self.a2 * self.a3 * _carlson_rg(x, y, z))

    def params(self) -> dict:
        out: dict = {"a1": self.a1, "a2": self.a2, "a3": self.a3}
        out["orientation_quat_xyzw"] = (None if self.orientation is None
                                        else self.orientation.as_quat().tolist())
        out["species"] = self.species
        out["head_to_flagellum_length"] = self.length_ratio
        return out


def _carlson_rg(x: float, y: float, z: float) -> float:
    """Carlson R_G(x, y, z) from R_F and R_D (DLMF 19.21.10)."""
    from scipy.special import elliprd, elliprf

    return 0.5 * (z * elliprf(x, y, z) - (x - z) * (y - z) * elliprd(x, y, z) / 3
                  + np.sqrt(x * y / z))


#: Flagellum point layouts: ``"centres"`` ((i + ½)/n, cell centres) or ``"ends"``
#: (linspace(0, 1, n): the junction and the tip included, as the NEAREST code).
FLAG_POINTS = ("centres", "ends")
#: Quadrature weights: ``"area"`` (each quadrature point carries its area / length element) or
#: ``"none"`` (every quadrature point carries its owner's force unweighted, as the NEAREST code).
WEIGHTS = ("area", "none")
#: Nearest-neighbour assignment: ``"per-part"`` (head quadrature points to head force points in
#: space, flagellum ones to flagellum ones in the flagellum parameter; fixed over the beat) or
#: ``"global"`` (one nearest-neighbour search over all points in space at every phase, as NEAREST).
ASSIGNMENTS = ("per-part", "global")

#: Largest quadrature spacing, in units of ε, that :meth:`Discretisation.quadrature_status`
#: accepts: above it the regularised kernel is under-resolved by the quadrature (docs/simulator.md:
#: at the default point counts, halving ε takes the flagellum spacing from 1.8 ε to 3.6 ε and the
#: swimming speed moves by 6-9 %).
MAX_QUAD_SPACING_EPS = 2.5


class CoarseQuadratureWarning(UserWarning):
    """The quadrature spacing is too coarse for the regularisation length ε."""


@dataclass(frozen=True)
class Discretisation:
    """Resolution and layout of the regularized-Stokeslet nearest-neighbour discretisation.

    Parameters
    ----------
    eps : float
        Regularisation length ε [L] (0.25 µm for a 45 µm flagellum).
    head_force_n, head_quad_n : int
        Cube-sphere resolution of the head force / quadrature points (6·n² points each).
    flag_force, flag_quad : int
        Flagellum force / quadrature points, uniform in the flagellum parameter (arclength for
        inextensible waveforms).
    flag_points : {"centres", "ends"}
        ``"centres"``: points at (i + ½)/n; ``"ends"``: ``linspace(0, 1, n)``, the junction
        and the tip included.
    head_grid : {"equiangular", "cube"}
        Cube-sphere face grid, uniform in the face angles or in the cube coordinates.
    weights : {"area", "none"}
        ``"area"``: quadrature points weighted by their area (head) or chord-length (flagellum)
        element, so the unknowns are force densities; ``"none"``: no weights, so the unknowns
        are forces per quadrature point (the swimming velocities do not depend on a constant
        factor per part, only on the relative weights within a part).
    assignment : {"per-part", "global"}
        Nearest-neighbour search within each body part (fixed over the beat) or over all points
        at every phase.

    Notes
    -----
    The point counts (136 force and 700 quadrature points, 414 unknowns) are those of the paper
    and of the Gallagher–Smith code.  The default layout (flagellum points on both ends, no
    weights, per-part search, equiangular head) was chosen by the convergence study of
    docs/simulator.md: at the default point counts its phase-wise body velocities are 1.0 % from
    the converged answer against 2.3 % for the cell-centre layout with weights, at the same cost.
    :meth:`nearest` takes all of the NEAREST code's conventions (its one global search makes
    the velocities jump where a quadrature point changes owner during the beat, which the
    spectral one-beat integration does not like); :meth:`legacy` is the earlier layout (cell
    centres, equiangular head, area weights, per-part search), with which the bundled lookup
    table was built.
    """

    eps: float = 0.25 / 45
    head_force_n: int = 4
    head_quad_n: int = 10
    flag_force: int = 40
    flag_quad: int = 100
    flag_points: str = "ends"
    head_grid: str = "equiangular"
    weights: str = "none"
    assignment: str = "per-part"

    def __post_init__(self):
        if not (self.eps > 0):
            raise ValueError(f"Discretisation.eps must be positive, got {self.eps}")
        for name in ("head_force_n", "head_quad_n", "flag_force", "flag_quad"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"Discretisation.{name} must be >= 1, got {getattr(self, name)}")
        if self.head_quad_n < self.head_force_n or self.flag_quad < self.flag_force:
            raise ValueError("quadrature sets must be at least as fine as the force sets "
                             f"(got head {self.head_force_n}/{self.head_quad_n}, "
                             f"flagellum {self.flag_force}/{self.flag_quad})")
        for name, allowed in (("flag_points", FLAG_POINTS), ("head_grid", HEAD_GRIDS),
                              ("weights", WEIGHTS), ("assignment", ASSIGNMENTS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"Discretisation.{name} must be one of {allowed}, "
                                 f"got {getattr(self, name)!r}")

    @classmethod
    def nearest(cls, eps: float = 0.25 / 45, head_force_n: int = 4, head_quad_n: int = 10,
                flag_force: int = 40, flag_quad: int = 100) -> "Discretisation":
        """The conventions of the Gallagher–Smith NEAREST code (Gallagher & Smith 2018).

        Flagellum force and quadrature points at ``linspace(0, 1, n)`` (junction and tip
        included), head grid uniform in the cube coordinates, no quadrature weights and one
        nearest-neighbour search over all points at every phase.
        """
        return cls(eps=eps, head_force_n=head_force_n, head_quad_n=head_quad_n,
                   flag_force=flag_force, flag_quad=flag_quad, flag_points="ends",
                   head_grid="cube", weights="none", assignment="global")

    @classmethod
    def legacy(cls, **kwargs) -> "Discretisation":
        """The layout of earlier spermtrack versions: cell centres, equiangular head grid, area
        weights, per-part search (what the bundled default lookup table was built with)."""
        base = dict(flag_points="centres", head_grid="equiangular", weights="area",
                    assignment="per-part")
        return cls(**{**base, **kwargs})

    def refined(self, factor: float = 2.0, eps: float | None = None) -> "Discretisation":
        """A finer discretisation: every point count scaled by ``factor`` (head n by ``factor``,
        so head point numbers by ``factor²``; ``head_force_n`` rounded to even with
        ``flag_points="ends"``), ε unchanged unless given."""
        r = lambda v: max(1, int(round(v * factor)))  # noqa: E731
        # with flagellum points on the ends, keep head_force_n even (an odd one puts a head force
        # point on the junction, on top of the flagellum's first point)
        nh = (max(2, 2 * int(round(self.head_force_n * factor / 2))) if self.flag_points == "ends"
              else r(self.head_force_n))
        return replace(self, head_force_n=nh, head_quad_n=r(self.head_quad_n),
                       flag_force=r(self.flag_force), flag_quad=r(self.flag_quad),
                       eps=self.eps if eps is None else eps)

    @property
    def n_force(self) -> int:
        return 6 * self.head_force_n**2 + self.flag_force

    @property
    def n_quad(self) -> int:
        return 6 * self.head_quad_n**2 + self.flag_quad

    def flagellum_parameters(self, n: int) -> np.ndarray:
        """Flagellum parameters of ``n`` points in this layout."""
        return flagellum_parameters(n, self.flag_points)

    def quadrature_spacing(self, head: "Head | None" = None) -> dict:
        """Largest quadrature spacing on the head and the flagellum [L] and in units of ε.

        Head: the largest distance from a head quadrature point to its nearest neighbour.
        Flagellum: the parameter step of the quadrature points (an arclength for inextensible
        waveforms of unit length).
        """
        head = Head() if head is None else head
        X, _ = head.surface(self.head_quad_n, self.head_grid)
        h_head = float(cKDTree(X).query(X, k=2)[0][:, 1].max())
        s = self.flagellum_parameters(self.flag_quad)
        h_flag = float(np.diff(s).max()) if s.size > 1 else 1.0
        return {"head": h_head, "flagellum": h_flag,
                "head_over_eps": h_head / self.eps, "flagellum_over_eps": h_flag / self.eps}

    def quadrature_status(self, head: "Head | None" = None) -> dict:
        """``{"status": "ok" | "coarse", ...spacings}``: coarse when a quadrature spacing exceeds
        :data:`MAX_QUAD_SPACING_EPS` ε (the kernel's width is not resolved)."""
        sp_ = self.quadrature_spacing(head)
        worst = max(sp_["head_over_eps"], sp_["flagellum_over_eps"])
        return {"status": "ok" if worst <= MAX_QUAD_SPACING_EPS else "coarse",
                "max_spacing_over_eps": worst, "limit_over_eps": MAX_QUAD_SPACING_EPS,
                **{f"quad_spacing_{k}": v for k, v in sp_.items()}}

    def params(self) -> dict:
        return asdict(self)


def flagellum_parameters(n: int, layout: str = "centres") -> np.ndarray:
    """Parameters of ``n`` flagellum points: cell centres (i + ½)/n of ``n`` equal cells
    (``"centres"``) or ``linspace(0, 1, n)``, both ends included (``"ends"``)."""
    if layout == "centres":
        return (np.arange(n) + 0.5) / n
    if layout == "ends":
        return np.linspace(0.0, 1.0, n)
    raise ValueError(f"flagellum layout must be one of {FLAG_POINTS}, got {layout!r}")


def flagellum_cells(s: np.ndarray) -> np.ndarray:
    """Cell boundaries (len(s) + 1) of sorted flagellum parameters ``s`` in [0, 1]: midpoints
    between neighbours, 0 and 1 at the ends (half cells at points on the ends)."""
    s = np.asarray(s, float)
    return np.concatenate([[0.0], (s[1:] + s[:-1]) / 2, [1.0]])


def nearest_neighbour_matrix(force: np.ndarray, quad: np.ndarray) -> sp.csr_matrix:
    """Sparse Q×N matrix ν with ν[q, j] = 1 when force point j is the nearest to quadrature point q.

    ``force`` (N, d) and ``quad`` (Q, d) are point coordinates (d = 3 for a surface, 1 for a
    flagellum parameter).
    """
    force = np.asarray(force, dtype=float).reshape(len(force), -1)
    quad = np.asarray(quad, dtype=float).reshape(len(quad), -1)
    owner = cKDTree(force).query(quad)[1]
    Q, N = len(quad), len(force)
    return sp.csr_matrix((np.ones(Q), (np.arange(Q), owner)), shape=(Q, N))


def check_ownership(nu: sp.spmatrix, part: str) -> None:
    """Raise ValueError unless every force point owns at least one quadrature point.

    A force point with no quadrature point gives a zero column in the system: it is singular.
    """
    counts = np.asarray(nu.sum(axis=0)).ravel()
    empty = np.flatnonzero(counts == 0)
    if empty.size:
        raise ValueError(
            f"{part}: force point(s) {empty[:10].tolist()}{' ...' if empty.size > 10 else ''} "
            f"own no quadrature point ({empty.size} of {nu.shape[1]}); the nearest-neighbour "
            "system would be singular. Use a finer quadrature set (or a coarser force set).")
