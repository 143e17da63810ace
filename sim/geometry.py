"""Head geometry and the nearest-neighbour discretisation (SPEC §3.2).

Dimensionless lengths (flagellum length 1).  The head is an ellipsoid centred at the body-frame
origin x0 = 0; the flagellum is attached where the +ξ3 axis leaves the head surface.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

__all__ = ["Head", "Discretisation", "CoarseQuadratureWarning", "cube_sphere",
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
    """

    a1: float = 1.6 / 45
    a2: float = 1.0 / 45
    a3: float = 2.0 / 45
    orientation: Rotation | None = field(default=None, compare=False)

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
        out = {"a1": self.a1, "a2": self.a2, "a3": self.a3}
        out["orientation_quat_xyzw"] = (None if self.orientation is None
                                        else self.orientation.as_quat().tolist())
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
#: at the default point counts, halving ε takes the flagellum from 1.8 ε to 3.6 ε and the swimming
#: speed moves by several per cent).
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
    and of the Gallagher–Smith code.  :meth:`nearest` also takes that code's layout conventions;
    :meth:`legacy` is the layout of spermtrack ≤ 0.x (cell centres, equiangular head, weights,
    per-part search), with which the bundled lookup table was built.
    """

    eps: float = 0.25 / 45
    head_force_n: int = 4
    head_quad_n: int = 10
    flag_force: int = 40
    flag_quad: int = 100
    flag_points: str = "centres"
    head_grid: str = "equiangular"
    weights: str = "area"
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
        if self.flag_points == "ends" and min(self.flag_force, self.flag_quad) < 2:
            raise ValueError("flag_points='ends' needs at least 2 flagellum force and quadrature points")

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
        so head point numbers by ``factor²``), ε unchanged unless given."""
        r = lambda v: max(1, int(round(v * factor)))  # noqa: E731
        return replace(self, head_force_n=r(self.head_force_n), head_quad_n=r(self.head_quad_n),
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
