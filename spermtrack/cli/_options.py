"""The command-line vocabulary: every shared option defined once, validated by type.

Option groups (typer ``Annotated`` aliases, used by every command that reads tracks):

* inputs: ``FILES...`` (files, directories or globs);
* import: ``--input-format/-i``, ``--map``, ``--fps``, ``--units``, ``--time-units``,
  ``--pixel-size-um``, ``--head-axis-forward``;
* beat frequency: ``--beat-frequency`` (hidden deprecated alias ``--beat-hz``);
* output: ``-o/--output`` (the result table), ``--format``, ``--wide``;
* parallelism: ``-j/--jobs`` (hidden deprecated alias ``--workers``).

Numbers are checked by their parser (:class:`Number`), so ``--ci 1.5``, ``--fps 0``,
``--fps nan`` or ``--n-boot -5`` exit 2 with one line naming the option, before any work.
"""
from __future__ import annotations

import math
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer


class Number:
    """Parser of a finite number in a range: ``Number(gt=0)``, ``Number(gt=0, lt=1)``,
    ``Number(ge=1, integer=True)`` (typer ``parser=``); a bad value is a usage error naming the option.

    NaN and infinities are always refused (a limit is a number, never "inf").
    """

    def __init__(self, *, gt: float | None = None, ge: float | None = None, lt: float | None = None,
                 le: float | None = None, integer: bool = False) -> None:
        self.gt, self.ge, self.lt, self.le, self.integer = gt, ge, lt, le, integer
        self.name = "integer" if integer else "number"
        self.__name__ = self.name  # click's FuncParamType (typer < 0.2x runs on click) names its type by it

    def describe(self) -> str:
        parts = []
        if self.gt is not None:
            parts.append(f"> {self.gt:g}")
        if self.ge is not None:
            parts.append(f">= {self.ge:g}")
        if self.lt is not None:
            parts.append(f"< {self.lt:g}")
        if self.le is not None:
            parts.append(f"<= {self.le:g}")
        return ("an integer" if self.integer else "a finite number") + (" " + " and ".join(parts) if parts else "")

    def __call__(self, value: Any) -> Any:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            v = float(value)
        else:
            try:
                v = float(str(value).strip())
            except ValueError:
                raise typer.BadParameter(f"{value!r} is not a number (expected {self.describe()})") from None
        if not math.isfinite(v):
            raise typer.BadParameter(f"{value!r} is not finite (expected {self.describe()})")
        if self.integer and v != int(v):
            raise typer.BadParameter(f"{value!r} is not an integer")
        bad = ((self.gt is not None and not v > self.gt) or (self.ge is not None and not v >= self.ge)
               or (self.lt is not None and not v < self.lt) or (self.le is not None and not v <= self.le))
        if bad:
            raise typer.BadParameter(f"{value!r} is out of range (expected {self.describe()})")
        return int(v) if self.integer else v


POSITIVE = Number(gt=0)
NON_NEGATIVE = Number(ge=0)
FINITE = Number()
FRACTION = Number(gt=0, lt=1)
COUNT = Number(ge=1, integer=True)
NON_NEGATIVE_INT = Number(ge=0, integer=True)

#: The most samples a command may be asked to generate (simulate --beats, --fps x --duration-s).
MAX_SAMPLES = 10_000_000


class InputFormat(str, Enum):
    auto = "auto"
    canonical = "canonical"
    generic = "generic"
    trackmate_csv = "trackmate-csv"
    trackmate_xml = "trackmate-xml"
    trackpy = "trackpy"
    mat = "mat"
    spermq_mf = "spermq-mf"


class LengthUnit(str, Enum):
    um = "um"
    nm = "nm"
    mm = "mm"
    px = "px"


class TimeUnit(str, Enum):
    s = "s"
    ms = "ms"
    frame = "frame"


class OutputFormat(str, Enum):
    table = "table"
    csv = "csv"
    json = "json"


# ---- inputs -------------------------------------------------------------------------------
Files = Annotated[list[Path], typer.Argument(
    help="Track files, directories or globs (a SpermQ-MF set by any of its *_coordX/Y/Z.txt files, once).",
    show_default=False)]

# ---- import -------------------------------------------------------------------------------
InputFormatOpt = Annotated[InputFormat, typer.Option("--input-format", "-i", help="Importer (auto: by suffix and content).")]
MapOpt = Annotated[str | None, typer.Option(
    "--map", help="Column mapping canonical=source, e.g. track_id=Cell,frame=Slice,x=PosX,y=PosY.")]
FpsOpt = Annotated[float | None, typer.Option(
    "--fps", parser=POSITIVE, help="Frames per second [1/s] (time = frame / fps); overrides the sidecar.")]
UnitsOpt = Annotated[LengthUnit | None, typer.Option(
    "--units", help="Length unit of the source positions (px needs --pixel-size-um).")]
TimeUnitsOpt = Annotated[TimeUnit | None, typer.Option("--time-units", help="Unit of the source time column.")]
PixelSizeOpt = Annotated[float | None, typer.Option(
    "--pixel-size-um", parser=POSITIVE, help="Micrometres per pixel [um] when --units px.")]
HeadForwardOpt = Annotated[bool, typer.Option(
    "--head-axis-forward", help="The source's head axis points forward (towards the head tip): flip it.")]


class AxisFit(str, Enum):
    auto = "auto"
    tilt = "tilt"
    clamped = "clamped"
    slope = "slope"
    tangent = "tangent"


AxisFitOpt = Annotated[AxisFit | None, typer.Option(
    "--axis-fit", help="SpermQ-MF (centreline) imports: how the head axis is found from the flagellum -- auto "
    "(default: tilt or clamped, whichever wave fits), tilt, clamped, slope (proximal slope, biased psi3) or "
    "tangent. Other formats carry their own orientation and ignore it.", show_default=False)]

# ---- conditioning ---------------------------------------------------------------------------
ConditionOpt = Annotated[bool | None, typer.Option(
    "--condition/--no-condition",
    help="Clean the tracks after import: reject jump frames and late trace starts, fill short gaps, split "
         "at long ones (default: on for SpermQ-MF exports, off otherwise; any option below turns it on).",
    show_default=False)]
JumpThresholdOpt = Annotated[float | None, typer.Option(
    "--jump-threshold", parser=POSITIVE,
    help="Jump frame: a step larger than the median step by this many robust SDs (default 10).")]
MaxGapOpt = Annotated[int | None, typer.Option(
    "--max-gap-frames", parser=NON_NEGATIVE_INT,
    help="Fill gaps of up to this many frames; longer gaps split the track (default 5; 0: no filling).")]
SmoothHzOpt = Annotated[float | None, typer.Option(
    "--smooth-hz", parser=POSITIVE, help="Low-pass the positions with this cutoff [Hz] (default: none).")]
SmoothBeatsOpt = Annotated[float | None, typer.Option(
    "--smooth-beats", parser=POSITIVE,
    help="Low-pass cutoff as a period in beats (cutoff = beat frequency / N; needs the beat frequency).")]
TraceStartOpt = Annotated[float | None, typer.Option(
    "--trace-start-tolerance-um", parser=POSITIVE,
    help="Reject a frame whose flagellum trace starts further than this down the previous one [um] (default 5).")]

# ---- species --------------------------------------------------------------------------------


class Species(str, Enum):
    human = "human"
    sea_urchin = "sea-urchin"
    custom = "custom"


SpeciesOpt = Annotated[Species | None, typer.Option(
    "--species", help="CASA criteria and beat band: human (WHO), sea-urchin (not graded), custom (needs "
                      "--beat-band; not graded). Default: the sidecar's species, else human.")]
BeatBandOpt = Annotated[str | None, typer.Option(
    "--beat-band", help="Physiological beat search band LO,HI [Hz] (default: the species preset's; "
                        "needed by --species custom).")]
BandAlias = Annotated[str | None, typer.Option("--band", hidden=True, help="Old spelling of --beat-band.")]

# ---- beat frequency -------------------------------------------------------------------------
BeatFrequencyOpt = Annotated[float | None, typer.Option(
    "--beat-frequency", parser=POSITIVE,
    help="Beat frequency [Hz] for every track of every file (default: the sidecar's, else estimated per track).")]
BeatHzAlias = Annotated[float | None, typer.Option("--beat-hz", parser=POSITIVE, hidden=True,
                                                   help="Deprecated spelling of --beat-frequency.")]

# ---- output ---------------------------------------------------------------------------------
OutputOpt = Annotated[Path | None, typer.Option(
    "-o", "--output", help="Write the result table to .csv, .parquet or .json (+ FILE.meta.json with the units).")]
FormatOpt = Annotated[OutputFormat, typer.Option("--format", help="Result on stdout: table, csv or json.")]
WideOpt = Annotated[bool, typer.Option("--wide", help="Terminal table: every column, however wide.")]

# ---- parallelism ----------------------------------------------------------------------------
JobsOpt = Annotated[int, typer.Option("--jobs", "-j", parser=NON_NEGATIVE_INT,
                                      help="Worker processes (0: all available cores).")]
WorkersAlias = Annotated[int | None, typer.Option("--workers", parser=NON_NEGATIVE_INT, hidden=True,
                                                  help="Deprecated spelling of --jobs.")]
SchedulerOpt = Annotated[str | None, typer.Option(
    "--scheduler", help="Run on a Dask cluster: scheduler address (tcp://HOST:8786) or 'local' (a temporary "
    "LocalCluster); default: local worker processes (--jobs).")]


def either(value: Any, alias: Any, name: str, alias_name: str) -> Any:
    """The option's value, or its deprecated alias's (both given and different: exit 2)."""
    if alias is None:
        return value
    if value is not None and value != alias:
        from ._app import fail

        raise fail(f"{name} and {alias_name} (its old spelling) disagree: {value} vs {alias}")
    return alias


def import_options(map: str | None = None, fps: float | None = None, units: Any = None, time_units: Any = None,
                   pixel_size_um: float | None = None, head_axis_forward: bool = False,
                   beat_frequency: float | None = None, axis_fit: Any = None) -> dict:
    """``read_tracks`` keyword arguments from the import options the user gave (and only those)."""
    opts = {"map": map, "fps": fps, "units": getattr(units, "value", units),
            "time_units": getattr(time_units, "value", time_units), "pixel_size_um": pixel_size_um,
            "beat_frequency_hz": beat_frequency, "axis_fit": getattr(axis_fit, "value", axis_fit)}
    opts = {k: v for k, v in opts.items() if v is not None}
    if head_axis_forward:
        opts["head_axis_forward"] = True
    return opts


#: What ``conditioning_settings`` returns when the user said nothing: on for SpermQ-MF only.
AUTO = "auto"


def conditioning_settings(condition: bool | None = None, jump_threshold: float | None = None,
                          max_gap_frames: int | None = None, smooth_hz: float | None = None,
                          smooth_beats: float | None = None, trace_start_tolerance_um: float | None = None) -> Any:
    """``ConditioningSettings`` from the conditioning options, None (off) or :data:`AUTO`."""
    given = {"jump_threshold": jump_threshold, "max_gap_frames": max_gap_frames, "smooth_hz": smooth_hz,
             "smooth_beats": smooth_beats, "trace_start_tolerance_um": trace_start_tolerance_um}
    given = {k: v for k, v in given.items() if v is not None}
    if condition is False:
        if given:
            from ._app import fail

            raise fail(f"--no-condition with conditioning options ({', '.join('--' + k.replace('_', '-') for k in given)})")
        return None
    if condition is None and not given:
        return AUTO
    from ..conditioning import ConditioningSettings

    try:
        return ConditioningSettings.from_options(**given)
    except ValueError as exc:
        from ._app import fail

        raise fail(str(exc)) from None


def parse_band(text: str | None, name: str = "--beat-band") -> tuple[float, float] | None:
    """``"LO,HI"`` (or ``"LO:HI"``) in Hz -> (lo, hi) with 0 < lo < hi, finite; None -> None; else exit 2."""
    from ._app import fail

    if text is None:
        return None
    try:
        lo, hi = (float(v) for v in text.replace(":", ",").split(","))
    except ValueError:
        raise fail(f"{name} must be LO,HI in Hz, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise fail(f"{name} must be finite with 0 < LO < HI, got {text!r}")
    return lo, hi


def species_preset(species: Species | None, band: tuple[float, float] | None = None) -> Any:
    """The species preset (``SpeciesPreset``) or None (the sidecar's, else human)."""
    from ._app import fail

    if species is None:
        return None
    from .. import species as sp

    if species is Species.custom:
        if band is None:
            raise fail("--species custom needs --beat-band LO,HI [Hz]")
        return sp.custom_species(beat_band_hz=band)
    return sp.get_species(species.value)


#: The parameter names of the shared import/conditioning/species/beat options (as the commands spell them).
READ_PARAMETERS = ("map", "fps", "units", "time_units", "pixel_size_um", "head_axis_forward", "axis_fit", "condition",
                   "jump_threshold", "max_gap_frames", "smooth_hz", "smooth_beats", "trace_start_tolerance_um",
                   "species", "beat_band", "band", "beat_frequency", "beat_hz")


class ReadOptions:
    """The checked import, conditioning, species and beat options of one command run.

    Attributes
    ----------
    conditioning : ConditioningSettings, None or :data:`AUTO`
        See :func:`conditioning_settings`.
    beat_band : (lo, hi) or None
        Beat search band [Hz] (``--beat-band``, or its old spelling ``--band``).
    species : SpeciesPreset or None
        See :func:`species_preset`.
    beat_frequency : float or None
        ``--beat-frequency`` [Hz] (or its old spelling ``--beat-hz``).
    imports : dict
        The ``read_tracks`` keyword arguments the user gave (:func:`import_options`).
    """

    def __init__(self, params: Any) -> None:
        missing = [k for k in READ_PARAMETERS if k not in params]
        if missing:  # a command without the whole option group: a programming error
            raise TypeError(f"read_options: the command lacks the parameters {', '.join(missing)}")
        p = {k: params[k] for k in READ_PARAMETERS}
        self.conditioning = conditioning_settings(p["condition"], p["jump_threshold"], p["max_gap_frames"],
                                                  p["smooth_hz"], p["smooth_beats"], p["trace_start_tolerance_um"])
        self.beat_band = parse_band(either(p["beat_band"], p["band"], "--beat-band", "--band"))
        self.species = species_preset(p["species"], self.beat_band)
        self.beat_frequency = either(p["beat_frequency"], p["beat_hz"], "--beat-frequency", "--beat-hz")
        self.imports = import_options(p["map"], p["fps"], p["units"], p["time_units"], p["pixel_size_um"],
                                      p["head_axis_forward"], self.beat_frequency, p["axis_fit"])

    @property
    def read_kwargs(self) -> dict:
        """Keyword arguments of ``_inputs.read_input`` / ``_inputs.start`` (besides the format)."""
        return {"conditioning": self.conditioning, "species": self.species, "beat_band": self.beat_band,
                **self.imports}

    @property
    def defaults(self) -> bool:
        """True when no import, conditioning, species or band option was given (a file is read as it is)."""
        return not self.imports and self.conditioning in (None, AUTO) and self.species is None \
            and self.beat_band is None


def read_options(params: Any) -> ReadOptions:
    """Check the shared read options of a command, given its parameters by name.

    Called first thing in a command as ``read_options(locals())`` (the parameters named in
    :data:`READ_PARAMETERS`); every bad value exits 2 with one line naming the option.
    """
    return ReadOptions(params)
