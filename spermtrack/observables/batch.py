"""Batch-level estimation steps over stacked equal-length tracks (used by :mod:`.driver`).

:func:`setup` lays out the sampling structure of a batch (whole-beat window, beat-phase
bins, bootstrap blocks and weights); :func:`orientation` estimates the precession axis, the
roll per beat and psi; :func:`path_observables` fits the screw of the head path and measures
the central axis, helix and average path. Both fill the per-track ``vals`` dicts and
``reasons`` lists of the batch namespace, with bootstrap standard errors and intervals.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from . import path as _path
from . import phase as _phase
from . import precession as _prec
from .bootstrap import block_weights, contract, standard_error, summarize
from .error_model import default_error_model
from .sampling import beat_blocks, block_sums, grouped_sum, sample_blocks, phase_bins, shifted, whole_beat_window

PSI = ["psi1_deg", "psi2_deg", "psi3_deg"]


def _angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle [deg] between vectors (..., 3), accurate near 0 and 180 (atan2 of cross and dot)."""
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), (u * v).sum(-1)))


def setup(ids, t, P, axes, f, fps, spb, time_unit, opts) -> SimpleNamespace:
    """Sampling structure of a batch: whole-beat window, phase bins, bootstrap blocks and weights."""
    B, N, _ = P.shape
    R = opts.n_boot
    K, J = whole_beat_window(N, spb)
    # beat-phase bins: fine (one per sample phase, up to max_fine_bins) for the point estimates,
    # coarse (<= max_bins) inside the bootstrap blocks, for the spread only
    fbins, nbf = phase_bins(N, spb, opts.max_fine_bins)
    NBF = int(nbf.max())
    nbc = np.minimum(nbf, opts.max_bins)
    NB = int(nbc.max())
    bins = fbins * nbc[:, None] // nbf[:, None]
    blk, n_blocks, edges = beat_blocks(N, spb, K, opts.max_blocks)
    KB = int(n_blocks.max())
    Wb = block_weights(n_blocks, R, KB, ids, opts.seed) if R > 0 else np.zeros((B, 0, KB))
    bi = np.arange(B)
    reasons: list[list[str]] = [[] for _ in range(B)]
    vals: list[dict] = [dict() for _ in range(B)]
    beats_total = (t[:, -1] - t[:, 0]) * f  # track duration in beats
    to_s = (1.0 / f) if time_unit == "s" else np.full(B, np.nan)  # seconds per beat
    nan = np.full(B, np.nan)

    win = blk >= 0
    nwin = win.sum(1)
    Pc = P - P[:, :1]  # translation invariance and numerical conditioning
    Pc = Pc - (Pc * win[..., None]).sum(1, keepdims=True) / nwin[:, None, None]
    prog = Pc[bi, J] - Pc[:, 0]  # advance over the whole beats: the mean progressive direction
    cell = np.where(win, blk * NB + bins, -1)  # (block, bin) of every sample
    ones = np.ones((B, N, 1))
    bc_blk = grouped_sum(ones, cell, KB * NB).reshape(B, KB, NB)  # samples per (block, coarse bin)
    fcell = np.where(win, fbins, -1)
    fcount = grouped_sum(ones, fcell, NBF)[..., 0]  # samples per fine bin

    return SimpleNamespace(**{k: v for k, v in locals().items()})

def orientation(g: SimpleNamespace):
    """Precession axis, roll per beat, psi (with bootstrap) of a batch; fills ``g.vals``/``g.reasons``.

    Returns ``(rotates, m, n_prog, theta, n_r_prog)``: rotation detected, lag in whole beats,
    axis along the progression, roll per beat [rad] and the replicate axes.
    """
    (B, N, R, K, J, n_blocks, edges, Wb, bi, reasons, vals, beats_total, to_s, nan, win, prog, axes, spb,
     time_unit, opts) = (
        g.B, g.N, g.R, g.K, g.J, g.n_blocks, g.edges, g.Wb, g.bi, g.reasons, g.vals, g.beats_total, g.to_s,
        g.nan, g.win, g.prog, g.axes, g.spb, g.time_unit, g.opts)
    # ---------------- orientation: precession axis, roll, psi ----------------------
    rotates = np.zeros(B, bool)
    m = np.ones(B, int)
    n_prog = np.full((B, 3), np.nan)
    theta = np.zeros(B)  # roll per beat [rad], signed about n_prog
    theta_r = np.full((B, R), np.nan)
    n_r_prog = np.full((B, R, 3), np.nan)
    if axes is not None:
        A = axes.shape[2]
        # stage 1: one-beat lag -> folded roll angle -> the best number of whole beats m
        # (the roll from the lagged pairs' azimuths: unbiased by noise, unlike the size of the differences)
        L1 = np.maximum(np.rint(spb).astype(int), 1)
        n1, _ = _prec.axis_from_scatter(_prec.scatter(_prec.lagged_differences(axes, L1, win)))
        theta1, _ = _prec.stroboscopic_roll(_prec.components(axes, n1), spb, win, np.ones(B, int))
        m = _prec.best_lag_beats(np.abs(theta1), K // 2)
        # stage 2: scatter at lag m beats (the start of the refinement below)
        L = np.rint(m * spb).astype(int)
        S = _prec.scatter(_prec.lagged_differences(axes, L, win))
        evals, evecs = np.linalg.eigh(S)
        n, eig = evecs[:, :, 0], evals
        npair = np.maximum(np.minimum(N - L, J), 1)
        rotates = (eig[:, 1] > 3 * eig[:, 0]) & (eig[:, 1] / npair > 1e-10)
        sgn = np.sign(np.einsum("bi,bi->b", n, prog))
        sgn = np.where(sgn == 0, 1, sgn)
        n_prog = n * sgn[:, None]
        # components of every axis on (u, w, n_prog): tilt and azimuth about n
        comp = _prec.components(axes, n_prog)  # (B, N, A, 3)
        # roll per beat modulo 360 deg: rotation about n between pairs of many whole beats (the start),
        # then axis and roll refined so that the co-rotating axes are periodic in the continuous beat phase
        m2 = np.maximum(K // 2, 1)
        theta_s0, _ = _prec.stroboscopic_roll(comp, spb, win, m2)
        pb = _phase.basis(N, spb, J)
        n_prog, theta_s, JJn, Jrn, u_ref = _phase.refine(axes, win, pb, n_prog, theta_s0, spb, rotates)
        theta_s = np.remainder(theta_s + np.pi, 2 * np.pi) - np.pi
        comp = _prec.components(axes, n_prog)
        if A == 3:
            # whole turns per beat: follow the most tilted axis continuously through the beats
            sinpsi = np.sqrt(np.clip(1 - comp[..., 2] ** 2, 0, 1)).mean(1)  # (B, A)
            ca = comp[bi, :, np.argmax(sinpsi, axis=1)]  # (B, N, 3)
            az = np.unwrap(np.arctan2(ca[..., 1], ca[..., 0]), axis=1)
            L2 = np.rint(m2 * spb).astype(int)
            az_l, ok2 = shifted(az[..., None], L2)
            ok2 = ok2 & win
            theta_c = np.where(ok2, az_l[..., 0] - az, 0.0).sum(1) / np.maximum(ok2.sum(1), 1) / (L2 / spb)
            turns = np.rint((theta_c - theta_s) / (2 * np.pi))
        else:
            # xi3 alone cannot tell them: a spin about xi3 of one turn per beat leaves xi3(t) as it
            # is (and its azimuth about n winds with the beat wobble, and is noise where xi3 nears
            # n): report the slow alias, roll in [-180, 180] deg per beat
            turns = np.zeros(B)
        theta = theta_s + 2 * np.pi * turns
        # psi: the periodic fit of xi_i . n in the continuous beat phase, averaged over the phase;
        # noise shrinkage c_i = E[cos(noise angle)] from the residuals of the co-rotating fit
        flip = np.sign((comp[:, :, -1, 2] * win).sum(1))
        flip = np.where(flip == 0, 1, flip)
        n_psi = n_prog * flip[:, None]
        G = pb.gram()
        P = G.shape[-1]
        Ginv = _phase.solve(G, np.broadcast_to(np.eye(P), G.shape).copy())
        dof = np.maximum(J - pb.n_terms, 1)[:, None]
        msk = win[..., None].astype(float)
        tr_cov = np.full((B, A), np.inf)
        # the frame may turn by a whole turn per beat more or less (xi3 often does): k = -1, 0, 1
        rolls = np.stack([(theta_s + 2 * np.pi * k) / spb for k in (-1, 0, 1)])
        msk_t = win[:, None, None, :].astype(float)
        y = _phase.corotating_many(_phase.sample_last(axes), np.broadcast_to(n_prog, (3, B, 3)), u_ref, rolls)
        y *= msk_t
        res = _phase.project_out_last(pb, Ginv, y.reshape(B, -1, N)).reshape(y.shape) * msk_t
        rss_k = (res**2).sum(-1)  # (B, 3 [k], 3A)
        for rss in (rss_k[:, 0], rss_k[:, 1], rss_k[:, 2]):
            tr_cov = np.minimum(tr_cov, (rss[:, :A] + rss[:, A:2 * A] + rss[:, 2 * A:]) / dof)
        var_n = rss_k[:, 1, 2 * A:] / dof  # noise variance of xi_i . n (k = 0)
        shrink = np.sqrt(np.clip(1 - tr_cov, 0.25, 1.0))
        xs = np.matmul(np.swapaxes(pb.X, 1, 2), (axes * msk[..., None]).reshape(B, N, A * 3)).reshape(B, P, A, 3)
        beta = np.matmul(Ginv, xs.reshape(B, P, -1)).reshape(B, P, A, 3)
        cos_e = np.einsum("bmp,bpai,bi->bma", pb.E, beta, n_psi) / shrink[:, None, :]
        lev = np.einsum("bmp,bpq,bmq->bm", pb.E, Ginv, pb.E)  # variance of the fit per unit noise
        var_e = lev[..., None] * var_n[:, None, :] / shrink[:, None, :] ** 2
        psi = _phase.mean_arccos(cos_e, var_e, pb.w)
        if R:
            # one Gauss-Newton step per replicate from the block sums of the normal equations
            JJ_r = contract(Wb, block_sums(JJn, edges))
            Jr_r = contract(Wb, block_sums(Jrn, edges))
            lam = 1e-9 * np.trace(JJ_r, axis1=-2, axis2=-1)[..., None, None] + 1e-300
            d_r = -np.linalg.solve(JJ_r + lam * np.eye(3), Jr_r[..., None])[..., 0]  # (B, R, 3)
            u0 = u_ref - (u_ref * n_prog).sum(-1, keepdims=True) * n_prog
            u0 /= np.linalg.norm(u0, axis=-1, keepdims=True)
            w0 = np.cross(n_prog, u0)
            n_r = n_prog[:, None] + d_r[..., :1] * u0[:, None] + d_r[..., 1:2] * w0[:, None]
            n_r /= np.linalg.norm(n_r, axis=-1, keepdims=True)
            theta_r = theta[:, None] + d_r[..., 2]
            n_r_prog = n_r
            # psi replicates: periodic fits from resampled blocks, with the replicate axis
            G_blk, xs_blk = _phase_block_sums(pb.X, axes * msk[..., None], edges)
            G_r = contract(Wb, G_blk) + (np.arange(P) >= pb.n_terms[:, None])[:, None, None, :] * np.eye(P)
            beta_r = _phase.solve(G_r, contract(Wb, xs_blk).reshape(B, R, P, -1)).reshape(B, R, P, A, 3)
            # (E beta) . n, contracted over the axis components first: (B, R, P, A), then the phases
            bn = np.matmul(beta_r.reshape(B, R, P * A, 3), (n_r * flip[:, None, None])[..., None]).reshape(B, R, P, A)
            cos_r = np.matmul(pb.E[:, None], bn)  # (B, R, M, A)
            psi_r = _phase.mean_arccos(cos_r / shrink[:, None, None, :], None, pb.w[:, None])
        else:
            psi_r = np.full((B, 0, A), np.nan)
        n_rot = np.abs(theta) * beats_total / (2 * np.pi)
        names = PSI if A == 3 else ["psi3_deg"]
        stats: dict = {name: (nan,) * 3 for name in names}
        if R:  # every angle's errors in one call: (angles x tracks) rows of replicates
            se, lo, hi = (x.reshape(A, B) for x in summarize(psi.T.reshape(-1), np.moveaxis(psi_r, 2, 0).reshape(A * B, -1),
                                                              opts.ci, np.tile(n_blocks, A)))
            stats = {name: (se[a], lo[a], hi[a]) for a, name in enumerate(names)}
        dT = 360.0 / np.degrees(np.abs(theta))
        dT_se = standard_error(dT, 360.0 / np.degrees(np.abs(theta_r)), n_blocks) if R else nan
        grow = np.ones((B, A))
        if R and opts.calibrated:
            # calibrated by simulation: bootstrap scale and the sampling error at this many samples per beat
            em = default_error_model()
            for a, name in enumerate(names):
                se0 = stats[name][0]
                se_b, lo_b, hi_b = stats[name]
                stats[name] = em.inflate(name, psi[:, a], se_b, lo_b, hi_b, spb, beats_total)
                with np.errstate(invalid="ignore", divide="ignore"):
                    grow[:, a] = np.where(se0 > 0, stats[name][0] / se0, 1.0)
            dT_se = np.sqrt(em.variance("rot_rate", dT_se, spb, dT, beats_total))
        if A == 3 and R:
            cv = np.full((B, 3), np.nan)
            for q, (i, k) in enumerate([(0, 1), (0, 2), (1, 2)]):
                xi = psi_r[:, :, i] - np.nanmean(psi_r[:, :, i], axis=1, keepdims=True)
                xk = psi_r[:, :, k] - np.nanmean(psi_r[:, :, k], axis=1, keepdims=True)
                cv[:, q] = np.nanmean(xi * xk, axis=1) * R / max(R - 1, 1) * n_blocks / np.maximum(n_blocks - 1, 1)
                cv[:, q] *= grow[:, i] * grow[:, k]
        for b in range(B):
            v = vals[b]
            if not rotates[b]:
                reasons[b].append("no rotation detected (planar beat?): precession axis and psi undefined")
                v.update(n_rotations=0.0, dT_rot_beats=np.inf, dT_rot_s=np.inf if time_unit == "s" else np.nan)
                theta[b] = 0.0
                continue
            v.update(nx=n_prog[b, 0], ny=n_prog[b, 1], nz=n_prog[b, 2], n_rotations=n_rot[b],
                     dT_rot_beats=dT[b], dT_rot_beats_se=dT_se[b], dT_rot_s=dT[b] * to_s[b],
                     dT_rot_s_se=dT_se[b] * to_s[b])
            if A == 1:
                reasons[b].append("only e3 known: psi3 only (psi1, psi2 and so the waveform asymmetry need the full "
                                  "orientation); dT_rot is the slow alias (roll per beat known modulo 360 deg: a fast "
                                  "rotator's true period is not knowable from e3)")
            if n_rot[b] < 1:
                reasons[b].append(f"fewer than one rotation ({n_rot[b]:.2f}): psi not estimated")
                continue
            for name in names:
                se, lo, hi = stats[name]
                a = names.index(name)
                v.update({name: psi[b, a], name + "_se": se[b], name + "_lo": lo[b], name + "_hi": hi[b]})
            if A == 3 and R:
                v.update(cov_psi1_psi2=cv[b, 0], cov_psi1_psi3=cv[b, 1], cov_psi2_psi3=cv[b, 2])
    else:
        for b in range(B):
            reasons[b].append("no orientation columns: precession axis, psi and dT_rot not estimated (path "
                              "observables only; the waveform needs the head orientation)")

    return rotates, m, n_prog, theta, n_r_prog


def _phase_block_sums(X: np.ndarray, axes: np.ndarray, edges: np.ndarray):
    """Per-block ``X^T X`` (B, KB, P, P) and ``X^T xi`` (B, KB, P, A, 3) over contiguous blocks of whole beats."""
    B, N, P = X.shape
    A = axes.shape[2]
    Xt = np.swapaxes(sample_blocks(X, edges), -1, -2)  # the blocks of the basis, gathered once
    G = np.matmul(Xt, sample_blocks(X, edges, zero_padding=False))
    xs = np.matmul(Xt, sample_blocks(axes.reshape(B, N, A * 3), edges, zero_padding=False))
    return G, xs.reshape(xs.shape[:2] + (P, A, 3))


def path_observables(g: SimpleNamespace, rotates, m, n_prog, theta, n_r_prog) -> None:
    """Screw fit of the path, central axis, helix, average path (with bootstrap); fills ``g.vals``."""
    (B, N, R, K, J, fbins, NBF, NB, n_blocks, edges, KB, Wb, bi, vals, to_s, nan, win, nwin, Pc, cell,
     bc_blk, fcell, fcount, fps, spb) = (
        g.B, g.N, g.R, g.K, g.J, g.fbins, g.NBF, g.NB, g.n_blocks, g.edges, g.KB, g.Wb, g.bi, g.vals,
        g.to_s, g.nan, g.win, g.nwin, g.Pc, g.cell, g.bc_blk, g.fcell, g.fcount, g.fps, g.spb)
    # ---------------- path: screw fit, central axis, helix ------------------------
    Lp = np.rint(m * spb).astype(int)
    own = ~rotates  # tracks whose screw lag comes from the path itself
    if own.any():
        L1 = np.maximum(np.rint(spb).astype(int), 1)
        c1 = _path.lagged_pair_sums(Pc, L1, win, edges[:, [0, -1]])
        R1, t1 = _path.kabsch(*(c[:, 0] for c in c1))
        _, ang1, _, _, _ = _path.screw(R1, t1)
        m_pos = _prec.best_lag_beats(np.abs(ang1), K // 2)
        m = np.where(own, m_pos, m)
        Lp = np.where(own, np.rint(m_pos * spb).astype(int), Lp)
    cnt, sx, sy, sxy = _path.lagged_pair_sums(Pc, Lp, win, edges)
    Rg, tg = _path.kabsch(cnt.sum(1), sx.sum(1), sy.sum(1), sxy.sum(1))
    a, phi, adv, point, straight = _path.screw(Rg, tg)
    centroid = (Pc * win[..., None]).sum(1) / nwin[:, None]
    point = np.where(straight[:, None], centroid, point)
    # continuous revolution per beat: the Kabsch angle fixes it modulo 2 pi / m; the branch
    # comes from the head roll (same screw) or from the unwrapped azimuth of the path
    rho_ref = theta * np.sign(np.einsum("bi,bi->b", np.where(rotates[:, None], n_prog, a), a))
    # the head centre follows the slow branch: the roll wrapped into (-180, 180] deg per beat
    if own.any():
        cp = _prec.components(Pc - point[:, None, :], a)
        az_path = np.unwrap(np.arctan2(cp[..., 1], cp[..., 0]), axis=1)
        rho_ref = np.where(own, (az_path[bi, J] - az_path[:, 0]) / K, rho_ref)
    rho_ref = np.remainder(rho_ref + np.pi, 2 * np.pi) - np.pi
    kbr = np.rint((rho_ref * m - phi) / (2 * np.pi))
    rho = np.where(straight, 0.0, (phi + 2 * np.pi * kbr) / m)
    speed = adv / (Lp / fps)
    with np.errstate(divide="ignore", invalid="ignore"):
        dT_tra = np.where(rho == 0, np.inf, 2 * np.pi / np.abs(rho))
        pitch = np.where(rho == 0, np.inf, adv / m * 2 * np.pi / np.abs(rho))
    gamma = _angle_deg(a, n_prog)

    # the head path seen from the frame that follows the average path (the screw flow turning
    # by the wrapped roll rho and advancing adv/m per beat) is beat-periodic: its mean is the
    # wiggle centre (average path), its phase-bin means minus that mean the wiggle
    phase = np.arange(N)[None, :] / spb[:, None]  # beats since the first sample
    cp = _prec.components(Pc - point[:, None, :], a)
    cos_t, sin_t = _phase.cos_sin_ramp(rho / spb, N)  # the turn rho per beat at every sample
    # (u + i v) exp(-i rho phase)
    h = np.stack([cp[..., 0] * cos_t + cp[..., 1] * sin_t, cp[..., 1] * cos_t - cp[..., 0] * sin_t,
                  cp[..., 2] - (adv / m)[:, None] * phase], -1)  # (B, N, 3)
    d_axis = np.hypot(cp[..., 0], cp[..., 1])
    stats = np.concatenate([d_axis[..., None], h], -1)  # (B, N, 4)
    fst = grouped_sum(stats, fcell, NBF)
    cst = grouped_sum(stats, cell, KB * NB).reshape(B, KB, NB, 4)

    def radii(st, count):
        """Helix radius (max of bin-mean axis distance), wiggle amplitude and average-path radius."""
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = st / count[..., None]
            hbar = st[..., 1:].sum(-2) / count.sum(-1)[..., None]
            env = np.nanmax(np.where(count > 0, mean[..., 0], np.nan), axis=-1)
            wig = np.linalg.norm(mean[..., 1:] - hbar[..., None, :], axis=-1)
            wig = np.nanmax(np.where(count > 0, wig, np.nan), axis=-1)
        return env, wig, np.hypot(hbar[..., 0], hbar[..., 1])

    helix_r, wiggle, avg_r = radii(fst, fcount)
    kappa, torsion = _path.swim_curvature_torsion(avg_r, pitch, rho, straight)
    path_pts = dict(dT_tra_beats=dT_tra, dT_tra_s=dT_tra * to_s, gamma_deg=gamma, helix_radius=helix_r,
                    average_path_radius=avg_r, wiggle_amplitude=wiggle, pitch=pitch, progressive_speed=speed,
                    kappa_swim=kappa, path_torsion=torsion)
    path_se = {k: nan for k in path_pts}
    if R:
        # a sample enters two lagged pairs (as start and as end): resample each sample's noise,
        # estimated as its residual from the beat-periodic path, as one unit (else the pairs'
        # telescoping cancellation is lost and the spread of speed and pitch is overstated)
        with np.errstate(invalid="ignore", divide="ignore"):
            hm = fst[..., 1:] / fcount[..., None]
        dh = h - hm[bi[:, None], np.where(win, fbins, 0)]
        # back to the lab: (du + i dv) exp(+i rho phase)
        zr_re = dh[..., 0] * cos_t - dh[..., 1] * sin_t
        zr_im = dh[..., 1] * cos_t + dh[..., 0] * sin_t
        u_, w_ = _prec.perpendicular_basis(a)
        resid = zr_re[..., None] * u_[:, None] + zr_im[..., None] * w_[:, None] + dh[..., 2:3] * a[:, None]
        resid[~win] = 0.0
        G = _path.pair_sum_influence(Pc, resid, Lp, win, edges)
        base = [cnt.sum(1), sx.sum(1), sy.sum(1), sxy.sum(1)]
        reps_s = [b[:, None] + contract(Wb - 1.0, g) for b, g in zip(base, G)]
        Rg_r, tg_r = _path.kabsch(*reps_s)
        a_r, phi_r, adv_r, _, _ = _path.screw(Rg_r, tg_r)
        s_al = np.sign(np.einsum("bri,bi->br", a_r, a))
        phi_r = phi_r * s_al
        rho_r = np.where(straight[:, None], 0.0, (phi_r + 2 * np.pi * kbr[:, None]) / m[:, None])
        with np.errstate(divide="ignore", invalid="ignore"):
            dT_tra_r = np.where(rho_r == 0, np.inf, 2 * np.pi / np.abs(rho_r))
            pitch_r = np.where(rho_r == 0, np.inf, adv_r / m[:, None] * 2 * np.pi / np.abs(rho_r))
        speed_r = adv_r / (Lp / fps)[:, None]
        gamma_r = _angle_deg(a_r * s_al[..., None], n_r_prog)
        h_r, w_r, r_r = radii(contract(Wb, cst), contract(Wb, bc_blk))
        k_r, tor_r = _path.swim_curvature_torsion(r_r, pitch_r, rho_r, straight[:, None])
        reps = dict(dT_tra_beats=dT_tra_r, dT_tra_s=dT_tra_r * to_s[:, None], gamma_deg=gamma_r, helix_radius=h_r,
                    average_path_radius=r_r, wiggle_amplitude=w_r, pitch=pitch_r, progressive_speed=speed_r,
                    kappa_swim=k_r, path_torsion=tor_r)
        keys = list(path_pts)  # every column's errors in one call: (columns x tracks) rows of replicates
        se_all = standard_error(np.concatenate([path_pts[k] for k in keys]), np.concatenate([reps[k] for k in keys]),
                                np.tile(n_blocks, len(keys))).reshape(len(keys), B)
        path_se = dict(zip(keys, se_all))
    for b in range(B):
        for k in path_pts:
            vals[b][k] = path_pts[k][b]
            vals[b][k + "_se"] = path_se[k][b]
        if not rotates[b]:
            vals[b]["gamma_deg"] = vals[b]["gamma_deg_se"] = np.nan
