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

__all__ = ["Head", "Discretisation", "cube_sphere", "nearest_neighbour_matrix",
           "check_ownership", "flagellum_parameters"]


def cube_sphere(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit-sphere points by projecting an equiangular grid on the cube's six faces.

    Parameters
    ----------
    n : int
        Points per face edge; 6·n² points in total (cell centres, so no point is shared by two
        faces).

    Returns
    -------
    points : (6n², 3) array
        Unit vectors.
    jacobians : (6n², 3, 2) array
        ∂p/∂(θ1, θ2) of the map from the face's angular coordinates θ ∈ [−π/4, π/4]² to the
        sphere, at each point (used for exact surface-area elements of the scaled ellipsoid).
    """
    if n < 1:
        raise ValueError(f"cube_sphere needs n >= 1, got {n}")
    theta = (np.arange(n) + 0.5) / n * (np.pi / 2) - np.pi / 4
    th1, th2 = np.meshgrid(theta, theta, indexing="ij")
    u, v = np.tan(th1).ravel(), np.tan(th2).ravel()
    du, dv = 1.0 / np.cos(th1).ravel() ** 2, 1.0 / np.cos(th2).ravel() ** 2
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

    def surface(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Surface points and their area weights.

        Parameters
        ----------
        n : int
            Cube-sphere resolution: 6·n² points.

        Returns
        -------
        points : (6n², 3) array
            Body-frame surface points [L].
        weights : (6n²,) array
            Surface-area element of each point's cell [L²] (midpoint rule in the face angles;
            they sum to the ellipsoid area with O(n⁻²) error).
        """
        p, J = cube_sphere(n)
        D = self.semi_axes
        X = p * D
        dX = J * D[None, :, None]
        h = (np.pi / 2 / n) ** 2
        w = np.linalg.norm(np.cross(dX[:, :, 0], dX[:, :, 1]), axis=1) * h
        if self.orientation is not None:
            X = self.orientation.apply(X)
        return X, w

    def area(self) -> float:
        """Exact surface area 4π a1 a2 a3 R_G(a1⁻², a2⁻², a3⁻²) [L²] (DLMF 19.33.1)."""
        x, y, z = 1.0 / self.semi_axes**2
        return float(4 * np.pi * self.a1 * self.a2 * self.a3 * _carlson_rg(x, y, z))

    def params(self) -> dict:
        out: dict[str, float | list[float] | None] = {"a1": self.a1, "a2": self.a2, "a3": self.a3}
        out["orientation_quat_xyzw"] = (None if self.orientation is None
                                        else self.orientation.as_quat().tolist())
        return out


def _carlson_rg(x: float, y: float, z: float) -> float:
    """Carlson R_G(x, y, z) from R_F and R_D (DLMF 19.21.10)."""
    from scipy.special import elliprd, elliprf

    return 0.5 * (z * elliprf(x, y, z) - (x - z) * (y - z) * elliprd(x, y, z) / 3
                  + np.sqrt(x * y / z))


@dataclass(frozen=True)
class Discretisation:
    """Resolution of the regularized-Stokeslet nearest-neighbour discretisation.

    Parameters
    ----------
    eps : float
        Regularisation length ε [L] (0.25 µm for a 45 µm flagellum).
    head_force_n, head_quad_n : int
        Cube-sphere resolution of the head force / quadrature points (6·n² points each).
    flag_force, flag_quad : int
        Flagellum force / quadrature points, at cell centres uniform in the flagellum parameter
        (arclength for inextensible waveforms).

    Notes
    -----
    The defaults (136 force and 700 quadrature points, 414 unknowns) are those of the paper and
    of the Gallagher–Smith code.
    """

    eps: float = 0.25 / 45
    head_force_n: int = 4
    head_quad_n: int = 10
    flag_force: int = 40
    flag_quad: int = 100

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

    def params(self) -> dict:
        return asdict(self)


def flagellum_parameters(n: int) -> np.ndarray:
    """Cell-centre parameters (i + ½)/n, i = 0 … n−1, of a flagellum cut into ``n`` equal cells."""
    return (np.arange(n) + 0.5) / n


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
