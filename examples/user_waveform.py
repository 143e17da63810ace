"""Simulate your own flagellar waveform with the spermtrack simulator (``sim``).

Any object with ``centreline(s, t)``, ``velocity(s, t)``, ``params()`` and ``name`` can be
swum (the ``sim.Waveform`` protocol).  Here: a Dresdner–Katz-like "activated" beat, a planar
travelling wave of the tangent angle whose amplitude grows towards the tip,

    θ(s, t) = (θ0 + θ1 s) cos(k s − t),     ξ(s, t) = ∫₀ˢ (sin θ, 0, cos θ) ds',

so s is exactly arclength (inextensible) and the flagellum leaves the head along +ξ3.  The
material velocity is differentiated analytically under the integral,
∂ξ/∂t = ∫₀ˢ ∂θ/∂t (cos θ, 0, −sin θ) ds'.

Run:  python examples/user_waveform.py
"""
import numpy as np

import sim


class TangentAngleWave:
    """Planar tangent-angle travelling wave (dimensionless: length 1, phase t in rad)."""

    name = "tangent_angle_wave"

    def __init__(self, theta0=0.3, theta1=0.9, k=2 * np.pi, nodes=32):
        self.theta0, self.theta1, self.k = theta0, theta1, k
        x, w = np.polynomial.legendre.leggauss(nodes)
        self._x, self._w = 0.5 * (x + 1), 0.5 * w  # Gauss–Legendre on [0, 1]

    def params(self):
        return {"model": self.name, "theta0": self.theta0, "theta1": self.theta1, "k": self.k}

    def _integrate(self, s, t, integrand):
        s = np.asarray(s, dtype=float)
        u = s[:, None] * self._x[None, :]            # quadrature nodes on [0, s] for every s
        amp = self.theta0 + self.theta1 * u
        phase = self.k * u - t
        theta = amp * np.cos(phase)
        values = integrand(theta, amp * np.sin(phase))  # (P, nodes, 3)
        return s[:, None] * np.einsum("pnc,n->pc", values, self._w)

    def centreline(self, s, t):
        return self._integrate(s, t, lambda th, th_t: np.stack(
            [np.sin(th), np.zeros_like(th), np.cos(th)], axis=-1))

    def velocity(self, s, t):
        return self._integrate(s, t, lambda th, th_t: np.stack(
            [th_t * np.cos(th), np.zeros_like(th), -th_t * np.sin(th)], axis=-1))


def main():
    wave = TangentAngleWave()
    assert isinstance(wave, sim.Waveform)

    # sanity check of the user's velocity against a finite difference of the positions
    s = np.linspace(0, 1, 21)
    h = 1e-5
    fd = (wave.centreline(s, 1.0 + h) - wave.centreline(s, 1.0 - h)) / (2 * h)
    print(f"velocity vs finite difference: max error {np.abs(fd - wave.velocity(s, 1.0)).max():.1e}")

    solver = sim.MobilitySolver(wave, head=sim.Head(), disc=sim.Discretisation())
    phases = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    U, Omega = solver.velocities(phases)  # body frame, per radian of beat phase

    length_um, beat_hz = 45.0, 10.0
    per_beat = 2 * np.pi * U.mean(axis=0)  # flagellum lengths per beat (small-rotation estimate)
    print("mean body-frame U  [L/beat]:", np.round(per_beat, 5))
    print("mean body-frame Ω  [rad/beat]:", np.round(2 * np.pi * Omega.mean(axis=0), 5))
    print(f"approximate swimming speed: {np.linalg.norm(per_beat) * length_um * beat_hz:.1f} µm/s "
          f"for a {length_um:.0f} µm flagellum beating at {beat_hz:.0f} Hz")
    # planar beat and a head symmetric about the beat plane: no out-of-plane motion
    print(f"out-of-plane |U2|, |Ω1|, |Ω3| max: {np.abs(U[:, 1]).max():.1e}, "
          f"{np.abs(Omega[:, 0]).max():.1e}, {np.abs(Omega[:, 2]).max():.1e}")

    xyz = sim.MobilitySolver(sim.XYZWaveform(k=2 * np.pi, B=0.0, alpha=0.0))
    U_xyz, _ = xyz.velocities(phases)
    print(f"xyz-model (k=2π, B=0, α=0) for comparison: U3 mean {2 * np.pi * U_xyz[:, 2].mean():.5f} L/beat")


if __name__ == "__main__":
    main()
