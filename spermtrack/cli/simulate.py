"""``spermtrack simulate``: one swimmer -> track table + summary of its exact observables.

A thin layer over :func:`sim.simulate` and :meth:`sim.Simulation.track_table`.
"""
from __future__ import annotations

import math
import re
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from . import _options as o
from ._app import EXIT_USAGE, OutputFormat, app, emit, fail, say
from ._output import atomic_path, check_output

if TYPE_CHECKING:  # pandas loads on first use: `--help` must not pay for it
    import pandas as pd


class Model(str, Enum):
    xyz = "xyz"
    kappa = "kappa"


class LengthConvention(str, Enum):
    arclength = "arclength"
    zeta = "zeta"


_PI = re.compile(r"^\s*([0-9]*\.?[0-9]*)\s*\*?\s*pi\s*$", re.IGNORECASE)


def parse_wavenumber(text: str) -> float:
    """``"pi"``, ``"2pi"``, ``"3*pi"``, ``"1.5pi"`` or a plain number -> k [1/L]."""
    m = _PI.match(text)
    if m:
        factor = m.group(1)
        return (float(factor) if factor else 1.0) * math.pi
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"--k {text!r}: expected pi, 2pi, 3pi or a number") from None
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"--k {text!r}: must be a positive finite wavenumber")
    return value


def head_and_discretisation(head_preset: str | None, head_um: str | None, length_um: float | None,
                            layout: str | None):
    """``--head``, ``--head-um`` and ``--layout`` -> (sim.Head or None, sim.Discretisation or None)."""
    import sim

    head = sim.Head.preset(head_preset) if head_preset else None
    if head_um:
        try:
            a = [float(v) for v in head_um.split(",")]
        except ValueError:
            a = []
        if len(a) != 3:
            raise ValueError(f"--head-um {head_um!r}: expected three semi-axes a1,a2,a3 in um")
        L = length_um or (sim.HEAD_PRESETS[sim.species_key(head_preset)]["flagellum_length_um"]
                          if head_preset else 45.0)
        head = sim.Head.from_um(a[0], a[1], a[2], flagellum_length_um=L, species=head.species if head else None)
    layouts = {None: None, "default": None, "nearest": sim.Discretisation.nearest,
               "legacy": sim.Discretisation.legacy}
    if layout not in layouts:
        raise ValueError(f"--layout {layout!r}: expected default, nearest or legacy")
    make = layouts[layout]
    return head, (make() if make else None)


def summary_frame(simulation, meta: dict, track_id: str) -> pd.DataFrame:
    """One-row table of the exact observables in the track's units (JSON-friendly scalars)."""
    import pandas as pd

    ex = meta["simulation"]["exact_track_units"]
    row = {"track_id": track_id, "status": "ok", "model": meta["simulation"]["model"]}
    row.update({f"param_{k}": v for k, v in meta["simulation"]["params"].items()
                if isinstance(v, (int, float, str, bool)) and k not in ("name", "model")})
    row["rotates"] = ex["rotates"]
    for key in ("psi1_deg", "psi2_deg", "psi3_deg", "roll_per_beat_deg", "dT_rot_beats", "dT_rot_s",
                "dT_tra_beats", "dT_tra_s", "gamma_deg", "progressive_speed", "helix_radius",
                "average_path_radius", "wiggle_amplitude", "pitch", "kappa_swim", "path_torsion"):
        row[key] = ex[key]
    for i, c in enumerate("xyz"):
        row[f"n{c}"] = ex["precession_axis"][i]
    exact = simulation.exact
    for i, c in enumerate("123"):
        row[f"U_b{c}"] = exact["U_b_mean"][i]
    for i, c in enumerate("123"):
        row[f"Omega_b{c}"] = exact["Omega_b_mean"][i]
    df = pd.DataFrame([row])
    L, T = meta["units"]["length"], meta["units"]["time"]
    units = {"helix_radius": L, "average_path_radius": L, "wiggle_amplitude": L, "pitch": L,
             "kappa_swim": f"1/{L}", "path_torsion": f"1/{L}", "progressive_speed": f"{L}/{T}", "dT_rot_beats": "beat",
             "dT_tra_beats": "beat", "dT_rot_s": "s", "dT_tra_s": "s"}
    units.update({c: "deg" for c in df.columns if c.endswith("_deg")})
    units.update({f"U_b{c}": "L per rad of beat phase" for c in "123"})
    units.update({f"Omega_b{c}": "rad per rad of beat phase" for c in "123"})
    df.attrs["units"] = units
    return df


def vertical(df: pd.DataFrame) -> pd.DataFrame:
    """The one-row summary as a (quantity, value, unit) table, for reading on a terminal."""
    import pandas as pd

    units = df.attrs.get("units", {})
    return pd.DataFrame({"quantity": list(df.columns), "value": list(df.iloc[0]),
                         "unit": [units.get(c, "") for c in df.columns]})


@app.command()
def simulate(
    model: Model = typer.Option(Model.xyz, "--model", help="Waveform model: xyz (shape in space) or kappa (curvature and torsion)."),
    k: str = typer.Option("2pi", "--k", help="xyz wavenumber: pi, 2pi, 3pi or a number [1/L]."),
    B: float = typer.Option(0.0, "--B", parser=o.FINITE, help="xyz one-sided shift asymmetry B (0 = symmetric)."),
    alpha: float = typer.Option(0.5, "--alpha", parser=o.FINITE, help="xyz out-of-plane amplitude (0 planar, 1 circular)."),
    length_convention: LengthConvention = typer.Option(
        LengthConvention.arclength, "--length-convention",
        help="xyz: cut at unit arclength (default) or zeta in [0, 1]."),
    kappa0: float = typer.Option(0.3, "--kappa0", parser=o.FINITE, help="kappa-model static curvature bias [1/L]."),
    tau: float = typer.Option(2.0, "--tau", parser=o.FINITE, help="kappa-model torsion [1/L] (0 planar)."),
    beats: float = typer.Option(None, "--beats", parser=o.POSITIVE, help="Duration in beats (default 10)."),
    samples_per_beat: float = typer.Option(None, "--samples-per-beat", parser=o.POSITIVE, help="Samples per beat (default 50)."),
    length_um: float = typer.Option(None, "--length-um", parser=o.POSITIVE, help="Flagellum length [um]: positions in um."),
    beat_hz: float = typer.Option(None, "--beat-frequency", parser=o.POSITIVE, help="Beat frequency [Hz]: times in s."),
    beat_hz_alias: o.BeatHzAlias = None,
    fps: float = typer.Option(None, "--fps", parser=o.POSITIVE, help="Frame rate [1/s] (with --duration-s and --beat-hz)."),
    duration_s: float = typer.Option(None, "--duration-s", parser=o.POSITIVE, help="Duration [s] (with --fps)."),
    noise_orient_deg: float = typer.Option(0.0, "--noise-orient-deg", parser=o.NON_NEGATIVE,
                                           help="Orientation noise sigma [deg] per rotation-vector "
                                                "component (RMS angle sqrt(3) sigma)."),
    noise_pos_um: float = typer.Option(0.0, "--noise-pos-um", parser=o.NON_NEGATIVE,
                                       help="Position noise sigma per coordinate [um] (needs --length-um)."),
    seed: int = typer.Option(None, "--seed", help="Seed of the noise generator."),
    n_phases: int = typer.Option(None, "--n-phases", parser=o.COUNT, help="Phase samples per beat (default: converged M)."),
    track_id: str = typer.Option("sim", "--track-id", help="track_id of the simulated track."),
    tracks_out: Path = typer.Option(None, "--tracks-out", help="Write the track table (.csv or .parquet + .meta.json)."),
    output: o.OutputOpt = None,
    out_format: OutputFormat = typer.Option(OutputFormat.table, "--format",
                                            help="Summary on stdout: table, csv or json."),
    # --- visualisation outputs (spermtrack.cli.view) ---
    head_preset: str = typer.Option(None, "--head-preset", help="Head preset: human (default head) or sea_urchin "
                                    "(semi-axes over the flagellum length; docs/simulator.md)."),
    head_um: str = typer.Option(None, "--head-um", help="Head semi-axes a1,a2,a3 [um] (beat plane, normal, long "
                                "axis), scaled by --length-um (default: the preset's flagellum, else 45 um)."),
    layout: str = typer.Option(None, "--layout", help="Discretisation layout: default, nearest (Gallagher-Smith "
                               "NEAREST conventions) or legacy (cell centres, as the bundled LUT)."),
    convergence: bool = typer.Option(False, "--convergence", help="Print a convergence study instead: change of "
                                     "U, Omega, psi and speed under refinement (x1, x1.5, x2 vs x3) and eps/2."),
    rrd: Path = typer.Option(None, "--rrd", help="Also write a rerun recording (.rrd): track, flagellum, "
                                                  "head in the lab and body frames."),
    movie: Path = typer.Option(None, "--movie", help="Also write an MP4: lab and body frames side by side "
                                                      "(one frame per sample)."),
) -> None:
    """Simulate one swimmer: exact observables and track table.

    The observables go to -o or stdout, the track table to --tracks-out.

    Lengths are in flagellum lengths and times in beats unless --length-um / --beat-hz are given.
    """
    import sim
    from sim.tracks import sample_times

    from ..io import write_tracks
    from ..tracks import Tracks

    beat_hz = o.either(beat_hz, beat_hz_alias, "--beat-frequency", "--beat-hz")
    if noise_pos_um and length_um is None:
        raise fail("--noise-pos-um is in um: give --length-um too")
    check_output(tracks_out, (), (".csv", ".parquet", ".pq"), what="--tracks-out")
    check_output(output)
    if tracks_out is not None and output is not None and tracks_out.absolute() == output.absolute():
        raise fail(f"-o {output}: is the track table (--tracks-out)")
    n = (duration_s * fps if fps is not None and duration_s is not None
         else (10.0 if beats is None else beats) * (50.0 if samples_per_beat is None else samples_per_beat))
    if n > o.MAX_SAMPLES:
        raise fail(f"{n:.3g} samples requested (--beats x --samples-per-beat or --fps x --duration-s); "
                   f"the limit is {o.MAX_SAMPLES:.0e}")
    try:
        if model is Model.xyz:
            waveform: sim.XYZWaveform | sim.KappaWaveform = sim.XYZWaveform(k=parse_wavenumber(k), B=B, alpha=alpha,
                                       length_convention=length_convention.value)
        else:
            waveform = sim.KappaWaveform(kappa0=kappa0, tau=tau)
    except (TypeError, ValueError) as exc:
        raise fail(str(exc))

    from .view import check_simulation_outputs, write_simulation_outputs

    check_simulation_outputs(rrd, movie)
    try:  # check the sampling arguments before the (slower) simulation
        sample_times(beats, samples_per_beat, fps, duration_s, beat_hz)
    except ValueError as exc:
        raise fail(str(exc))
    try:
        head, disc = head_and_discretisation(head_preset, head_um, length_um, layout)
    except ValueError as exc:
        raise fail(str(exc))
    if convergence:
        from sim.convergence import convergence_study, format_study

        say(f"convergence study of {waveform!r} (about a minute) ...")
        rows = convergence_study(waveform, head=head, disc=disc, n_phases=n_phases or 16)
        typer.echo(format_study(rows))
        return
    say(f"simulating {waveform!r} ...")
    try:
        simulation = sim.simulate(waveform, head=head, disc=disc, n_phases=n_phases)
    except (ValueError, FloatingPointError, RuntimeError) as exc:
        raise fail(f"simulation failed: {exc}", code=EXIT_USAGE)
    try:
        df, meta = simulation.track_table(beats=beats, samples_per_beat=samples_per_beat, fps=fps,
                                          duration_s=duration_s, length_um=length_um,
                                          beat_hz=beat_hz, track_id=track_id,
                                          noise_pos=noise_pos_um, noise_orient_deg=noise_orient_deg,
                                          seed=seed)
    except ValueError as exc:
        raise fail(str(exc))
    meta["provenance"] = {"command": "spermtrack simulate"}
    tracks = Tracks(df, meta)
    if tracks_out is not None:
        with atomic_path(tracks_out) as tmp:
            write_tracks(tracks, tmp)
        say(f"wrote {len(df)} samples to {tracks_out} (+ sidecar)")
    # Hook: further outputs of the same simulation (--rrd, --movie) are added here by the
    # visualisation CLI; they receive `simulation` (centreline) and `tracks`.
    write_simulation_outputs(simulation, tracks, rrd, movie)
    summary = summary_frame(simulation, meta, track_id)
    if out_format is OutputFormat.table and output is None:
        summary = vertical(summary)
    emit(summary, out_format, output, title=f"{track_id}: exact observables", command="simulate")
