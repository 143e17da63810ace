"""Analytic screw motions with exactly known orientation and path observables, for the observables tests.

A steady swimmer: head frame ``R(phi) = Rot(n, theta phi) R_tilt W(phi)`` and head path
``x(phi) = Rot(n, theta phi) (c0 + w(phi)) + n v phi`` (phi = time in beats; W and w
1-periodic: the beat). One beat later everything has moved by the same screw about the
axis through the origin along n, like a simulated sperm.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.orientation import rotation_columns


@dataclass
class Screw:
    theta_deg: float = 40.0          # roll per beat
    n: tuple = (0.3, -0.2, 0.93)     # precession axis (progressive direction)
    tilt: tuple = (2.9, 0.35, 0.2)   # rotvec of R_tilt (xi3 roughly against n)
    wobble: tuple = (0.25, 0.12)     # beat wobble amplitudes [rad] about body xi2 / xi1
    c0: tuple = (6.0, 0.0, 0.0)      # offset of the average path from the axis [um] (before projection)
    wiggle: tuple = (2.0, 0.8, 0.3)  # beat-scale wiggle amplitudes [um]
    v: float = 3.0                   # advance along n per beat [um]
    beat_hz: float = 10.0
    origin: tuple = (1.0, 2.0, -3.0)
    nvec: np.ndarray = field(init=False)

    def __post_init__(self):
        n = np.asarray(self.n, float)
        self.nvec = n / np.linalg.norm(n)
        u = np.cross([1.0, 0, 0], self.nvec)
        self._u = u / np.linalg.norm(u)
        self._w = np.cross(self.nvec, self._u)

    # body part (1-periodic) ---------------------------------------------------------
    def body(self, phi):
        phi = np.asarray(phi, float)
        a2, a1 = self.wobble
        W = Rotation.from_rotvec(np.column_stack([a1 * np.cos(2 * np.pi * phi), a2 * np.sin(2 * np.pi * phi),
                                                  0.05 * np.sin(4 * np.pi * phi)]))
        return Rotation.from_rotvec(self.tilt) * W

    def wig(self, phi):
        phi = np.asarray(phi, float)[:, None]
        A = np.asarray(self.wiggle)
        c0 = self.c0[0] * self._u + self.c0[2] * self.nvec
        return (c0 + A[0] * np.sin(2 * np.pi * phi) * self._w + A[1] * np.cos(2 * np.pi * phi) * self._u
                + A[2] * np.sin(4 * np.pi * phi) * self.nvec)

    def spin(self, phi):
        return Rotation.from_rotvec(np.outer(np.radians(self.theta_deg) * np.asarray(phi, float), self.nvec))

    def position(self, phi):
        """Head positions (n, 3) [um] at beat phase ``phi`` [beats] (Rodrigues rotation about n)."""
        phi = np.asarray(phi, float)
        r = self.wig(phi)
        a = np.radians(self.theta_deg) * phi
        n = self.nvec
        c, s = np.cos(a)[:, None], np.sin(a)[:, None]
        rot = r * c + np.cross(n, r) * s + np.outer(r @ n, n) * (1 - c)
        return rot + np.outer(self.v * phi, n) + np.asarray(self.origin)

    def motion(self, phi):
        """Positions (n, 3) [um] and orientations at beat phase ``phi`` [beats]."""
        phi = np.asarray(phi, float)
        return self.position(phi), self.spin(phi) * self.body(phi)

    # exact observables ----------------------------------------------------------------
    def exact(self, n_quad: int = 2000) -> dict:
        phi = (np.arange(n_quad) + 0.5) / n_quad
        ax = self.body(phi).as_matrix()  # rotation about n does not change angles with n
        cosv = np.einsum("nij,i->nj", ax, self.nvec)
        psi = np.degrees(np.arccos(cosv)).mean(axis=0)
        if psi[2] > 90:
            psi = 180 - psi
        th = np.radians(self.theta_deg)
        wrapped = np.remainder(th + np.pi, 2 * np.pi) - np.pi  # the head centre's (slow) revolution
        # distances from the axis through the origin along n
        r = self.wig(phi)
        rperp = r - np.outer(r @ self.nvec, self.nvec)
        # head path in the frame following the average path: turn back by the wrapped roll
        x = self.position(phi) - np.asarray(self.origin) - np.outer(self.v * phi, self.nvec)
        back = Rotation.from_rotvec(np.outer(-wrapped * phi, self.nvec)).apply(x)
        hbar = back.mean(axis=0)
        bperp = hbar - (hbar @ self.nvec) * self.nvec
        return {
            "psi1_deg": psi[0], "psi2_deg": psi[1], "psi3_deg": psi[2],
            "dT_rot_beats": 2 * np.pi / abs(th), "dT_tra_beats": 2 * np.pi / abs(wrapped),
            "helix_radius": np.linalg.norm(rperp, axis=1).max(),
            "average_path_radius": np.linalg.norm(bperp),
            "wiggle_amplitude": np.linalg.norm(back - hbar, axis=1).max(),
            "pitch": self.v * 2 * np.pi / abs(wrapped),
            "progressive_speed": self.v * self.beat_hz,
            "n": self.nvec,
        }

    def table(self, fps: float = 200.0, beats: float = 20.0, track_id: str = "s", t0: float = 0.0,
              noise_pos: float = 0.0, noise_orient_deg: float = 0.0, rng=None, orientation: str = "full"):
        """Canonical rows sampled at ``fps`` [Hz] over ``beats`` beats from time ``t0`` [s]."""
        n = int(round(beats * fps / self.beat_hz)) + 1
        t = t0 + np.arange(n) / fps
        x, rot = self.motion(t * self.beat_hz)
        rng = rng if rng is not None else np.random.default_rng(0)
        if noise_pos:
            x = x + rng.normal(0, noise_pos, x.shape)
        if noise_orient_deg:
            rot = rot * Rotation.from_rotvec(rng.normal(0, np.radians(noise_orient_deg), (n, 3)))
        df = pd.DataFrame({"track_id": track_id, "t": t, "x": x[:, 0], "y": x[:, 1], "z": x[:, 2]})
        if orientation == "full":
            df = pd.concat([df, rotation_columns(rot)], axis=1)
        elif orientation == "e3":
            e3 = rot.as_matrix()[:, :, 2]
            df = df.assign(e3x=e3[:, 0], e3y=e3[:, 1], e3z=e3[:, 2])
        return df


def tracks_of(frames, beat_hz=10.0, **meta) -> Tracks:
    m = {"beat_frequency_hz": beat_hz, "units": {"length": "um", "time": "s"}}
    m.update(meta)
    return Tracks(pd.concat(frames, ignore_index=True), m)
