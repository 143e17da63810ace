"""Species presets: CASA class thresholds, the physiological beat band and typical cell sizes.

Every number carries its source. A preset without a published criterion says so (``None``)
instead of borrowing the human one: CASA then reports the class as None with a status.

=============  ============================  =========================  ==================
preset         motility grades               hyperactivation            beat band (Hz)
=============  ============================  =========================  ==================
``human``      WHO 2021 (25 / 5 um/s)        Mortimer & Swan, 60 Hz     5 - 40
``sea_urchin`` none published                not defined                20 - 90
``custom``     given by the user             given by the user          given by the user
=============  ============================  =========================  ==================

Sources
-------
* WHO laboratory manual for the examination and processing of human semen, 6th edition
  (2021): rapidly progressive >= 25 um/s, slowly progressive 5 to < 25 um/s,
  non-progressive < 5 um/s (at 37 C).
* Human hyperactivation: VCL >= 150 um/s, LIN <= 50 %, ALH >= 7 um at 60 Hz (Mortimer S.T. &
  Swan M.A. 1995, Hum. Reprod. 10:873; Mortimer S.T. 2000, J. Androl. 21:515). Frame-rate
  dependent: VCL and ALH rise with the frame rate.
* Human beat: body-frame beat frequency of free-swimming cells typically 15-25 Hz at 37 C (a
  range of literature values, not one study); the band 5-40 Hz keeps slower hyperactivated beats.
  Flagellum about 50 um (midpiece + principal piece + end piece; reported values 45-55 um).
* Sea urchin: beat about 40-55 Hz at 16-20 C (Gibbons & Gibbons 1972, J. Cell Biol. 54:75;
  Brokaw 1965), flagellum about 40-45 um (Arbacia, Strongylocentrotus). There is no
  WHO-like motility grading and no hyperactivation criterion for sea-urchin sperm (their
  chemotactic turns are a different behaviour): both are None.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .casa.classes import CasaThresholds

#: Species names that mean "not stated" (simulations, the project's synthetic data).
UNSTATED = ("", "synthetic", "simulation", "simulated", "unknown")


@dataclass(frozen=True)
class SpeciesPreset:
    """CASA criteria and beat band of one species.

    Attributes
    ----------
    name : str
        Registry key (``"human"``, ``"sea_urchin"``, ``"custom"``).
    label : str
        Human-readable name.
    grades : CasaThresholds or None
        Speed thresholds for the motility grade (rapid / slow / non-progressive) and, when
        ``hyperactivation`` is True, the hyperactivation criteria. None: no published criterion
        (grades are None).
    hyperactivation : bool
        Whether the hyperactivation criteria in ``grades`` apply (False: hyperactivation None).
    beat_band_hz : (float, float)
        Physiological body-frame beat frequency band (Hz) searched by the beat analysis.
    flagellum_length_um, beat_frequency_hz : float or None
        Typical values (for simulations and defaults).
    sources : dict
        Where each number comes from.
    status : str
        Why a class is missing (empty when the preset grades everything).
    """

    name: str
    label: str
    grades: CasaThresholds | None
    hyperactivation: bool
    beat_band_hz: tuple[float, float]
    flagellum_length_um: float | None = None
    beat_frequency_hz: float | None = None
    sources: dict = field(default_factory=dict)
    status: str = ""

    def __post_init__(self) -> None:
        lo, hi = self.beat_band_hz
        if not (0 < lo < hi):
            raise ValueError(f"species {self.name!r}: beat_band_hz must be (low, high) with 0 < low < high, "
                             f"got {self.beat_band_hz!r}")
        if self.hyperactivation and self.grades is None:
            raise ValueError(f"species {self.name!r}: hyperactivation criteria need thresholds")

    def to_dict(self) -> dict:
        return {"name": self.name, "label": self.label, "grades": None if self.grades is None else self.grades.to_dict(),
                "hyperactivation": self.hyperactivation, "beat_band_hz": list(self.beat_band_hz),
                "flagellum_length_um": self.flagellum_length_um, "beat_frequency_hz": self.beat_frequency_hz,
                "status": self.status}


HUMAN = SpeciesPreset(
    name="human", label="human", grades=CasaThresholds(), hyperactivation=True, beat_band_hz=(5.0, 40.0),
    flagellum_length_um=50.0, beat_frequency_hz=20.0,
    sources={"grades": "WHO laboratory manual, 6th edition (2021)",
             "hyperactivation": "Mortimer & Swan 1995; Mortimer 2000 (60 Hz)",
             "beat_band_hz": "free-swimming human sperm typically 15-25 Hz at 37 C (literature range)",
             "flagellum_length_um": "about 50 um (reported 45-55 um)"})

SEA_URCHIN = SpeciesPreset(
    name="sea_urchin", label="sea urchin", grades=None, hyperactivation=False, beat_band_hz=(20.0, 90.0),
    flagellum_length_um=42.0, beat_frequency_hz=50.0,
    sources={"beat_band_hz": "40-55 Hz at 16-20 C (Gibbons & Gibbons 1972; Brokaw 1965)",
             "flagellum_length_um": "about 40-45 um (Arbacia, Strongylocentrotus)"},
    status="sea urchin: no published motility-grade or hyperactivation criteria (WHO grades are for human "
           "sperm): not graded")

#: Named presets. ``custom`` is made with :func:`custom_species`.
SPECIES: dict[str, SpeciesPreset] = {"human": HUMAN, "sea_urchin": SEA_URCHIN}

_ALIASES = {"homo sapiens": "human", "h. sapiens": "human", "sea urchin": "sea_urchin", "sea-urchin": "sea_urchin",
            "urchin": "sea_urchin", "arbacia punctulata": "sea_urchin", "strongylocentrotus purpuratus": "sea_urchin"}


def _key(name: str) -> str:
    k = " ".join(str(name).strip().lower().split())
    return _ALIASES.get(k, k.replace(" ", "_"))


def custom_species(*, grades: CasaThresholds | dict | None = None, hyperactivation: bool | None = None,
                   beat_band_hz: tuple[float, float], name: str = "custom", label: str | None = None,
                   flagellum_length_um: float | None = None, beat_frequency_hz: float | None = None) -> SpeciesPreset:
    """A user-defined preset (the ``custom`` species).

    ``grades`` as :class:`~spermtrack.casa.CasaThresholds` or a dict of its fields; None: not
    graded. ``hyperactivation`` defaults to True when ``grades`` is given.
    """
    th = None if grades is None else CasaThresholds.from_any(grades)
    hyper = th is not None if hyperactivation is None else bool(hyperactivation)
    status = "" if th is not None else f"{name}: no grading criteria given: not graded"
    if th is not None and not hyper:
        status = f"{name}: no hyperactivation criterion given"
    return SpeciesPreset(name=name, label=label or name, grades=th, hyperactivation=hyper,
                         beat_band_hz=(float(beat_band_hz[0]), float(beat_band_hz[1])),
                         flagellum_length_um=flagellum_length_um, beat_frequency_hz=beat_frequency_hz,
                         sources={"all": "user-defined"}, status=status)


def get_species(name_or_meta: str | dict | SpeciesPreset | None = None, *, default: str = "human") -> SpeciesPreset:
    """The preset for a name, a sidecar dict (its ``species``) or a preset.

    Parameters
    ----------
    name_or_meta : str, dict, SpeciesPreset or None
        A preset name (``"human"``, ``"sea_urchin"``, aliases such as ``"sea urchin"``), a
        sidecar dict, or a preset (returned as is). None, an empty name or a name in
        :data:`UNSTATED` ("synthetic", ...) gives ``default``.
    default : str
        Preset used when no species is stated (human: the toolkit's historic default).

    Returns
    -------
    SpeciesPreset
        For a name given directly that has no preset: ``ValueError`` (listing the presets).
        For a sidecar naming a species without preset: a preset with no criteria
        (``grades=None``) and a status saying so -- human thresholds are never applied to it.
    """
    if isinstance(name_or_meta, SpeciesPreset):
        return name_or_meta
    from_meta = isinstance(name_or_meta, dict)
    name = name_or_meta.get("species") if isinstance(name_or_meta, dict) else name_or_meta
    if name is None or _key(name) in UNSTATED:
        return SPECIES[default]
    key = _key(name)
    if key in SPECIES:
        return SPECIES[key]
    if key == "custom":
        raise ValueError("species 'custom' needs its thresholds and beat band: use spermtrack.species.custom_species(...)")
    if not from_meta:
        raise ValueError(f"unknown species {name!r}; presets: {', '.join(SPECIES)} (or custom_species(...))")
    return SpeciesPreset(name=key, label=str(name), grades=None, hyperactivation=False, beat_band_hz=(1.0, 200.0),
                         sources={}, status=f"species {name!r} has no preset: not graded (human thresholds are not "
                                            "applied to other species)")


def beat_band_hz(name: str | dict | SpeciesPreset | None = None) -> tuple[float, float]:
    """Physiological beat band (Hz) of a species (name, sidecar dict or preset); default human."""
    return get_species(name).beat_band_hz
