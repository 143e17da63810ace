"""TrackMate XML (``File > Save``): spots, edges and tracks of a TrackMate model.

Tracks are recovered by walking each ``<Track>``'s edges: the spots a track's edges touch are its
samples, sorted by time. An edge's ``SPOT_SOURCE_ID`` is not always the earlier spot (edges
may be stored reversed, e.g. after manual editing), so direction is not trusted. Units come
from ``<Model spatialunits= timeunits=>``; when time is in frames, the frame interval comes from
``<ImageData timeinterval=>`` (or ``fps``). Spots that belong to no track, tracks removed by
TrackMate's track filters (absent from ``<FilteredTracks>``) and branching tracks are reported.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import defusedxml.ElementTree as DET
from defusedxml import DefusedXmlException

import numpy as np
import pandas as pd

from ..limits import check_regular_file, positive_finite
from ..problems import Problem
from ..tracks import Tracks
from .finalize import finalize_tracks
from .units import FRAME_NAMES, normalise_unit

SPOT_KEYS = {"POSITION_X": "x", "POSITION_Y": "y", "POSITION_Z": "z", "POSITION_T": "t", "FRAME": "frame"}


def read_trackmate_xml(path: str | Path, *, fps: float | None = None, units: str | None = None,
                       pixel_size_um: float | None = None, include_filtered: bool = False,
                       head_axis_forward: bool = False) -> Tracks:
    """Read a TrackMate XML file.

    Parameters
    ----------
    fps : float, optional
        Frames per second, used only when the file's time unit is frames and it has no
        frame interval.
    units : str, optional
        Override the file's spatial unit.
    include_filtered : bool
        Also import tracks that TrackMate's track filters removed (default: reported, not used).
    """
    path = Path(path)
    where = f"{path}: "
    check_regular_file(path, "track")
    try:  # defusedxml: no DOCTYPE, no entity expansion, no external resources
        root = DET.parse(path, forbid_dtd=True).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"{where}not valid XML ({exc})") from None
    except DefusedXmlException as exc:
        raise ValueError(f"{where}refused: the XML declares a DOCTYPE or entities, which TrackMate files never "
                         f"do ({type(exc).__name__})") from None
    model = root.find("Model")
    if root.tag != "TrackMate" or model is None:
        raise ValueError(f"{where}not a TrackMate XML file (no <TrackMate><Model>)")
    space_unit = normalise_unit(model.get("spatialunits")) or "um"
    time_unit = normalise_unit(model.get("timeunits")) or "s"
    image = root.find("Settings/ImageData")
    problems: list[Problem] = []
    interval = None
    if image is not None:
        for attr in ("timeinterval", "frameinterval"):
            if image.get(attr):
                try:
                    interval = positive_finite(float(image.get(attr)), f"<ImageData {attr}=>", where)
                except ValueError:
                    problems.append(Problem("bad_frame_interval", f"<ImageData {attr}={image.get(attr)!r}> is not a "
                                            "positive number: not used (give fps)", severity="warning", file=str(path)))
    spot_elems = model.findall("AllSpots/SpotsInFrame/Spot")
    spots = pd.DataFrame([{k: s.get(k) for k in ["ID", *SPOT_KEYS]} for s in spot_elems])
    if spots.empty:
        raise ValueError(f"{where}no spots in the file")
    spots["_row"] = np.arange(len(spots))
    spots = spots.set_index("ID", drop=False)
    filtered = {t.get("TRACK_ID") for t in model.findall("FilteredTracks/TrackID")}
    has_filter = model.find("FilteredTracks") is not None
    owner: dict[str, str] = {}
    for track in model.findall("AllTracks/Track"):
        tid = track.get("TRACK_ID") or track.get("name") or ""
        edge_ids = {e.get(k, "") for e in track.findall("Edge") for k in ("SPOT_SOURCE_ID", "SPOT_TARGET_ID")}
        unknown = sorted(i for i in edge_ids if i not in spots.index)
        if unknown:
            problems.append(Problem("unknown_spot", f"edges refer to spot IDs not in AllSpots: {unknown[:10]}",
                                    file=str(path), track_id=tid))
        ids = [i for i in edge_ids if i in spots.index]
        if has_filter and tid not in filtered and not include_filtered:
            problems.append(Problem.for_rows("filtered_track", "track removed by TrackMate's track filters: not "
                                             "used (include_filtered=True to keep it)", spots.loc[ids, "_row"],
                                             severity="info", file=str(path), track_id=tid))
            continue
        for i in ids:
            owner[i] = tid
        out_deg = pd.Series([e.get("SPOT_SOURCE_ID") for e in track.findall("Edge")]).value_counts()
        in_deg = pd.Series([e.get("SPOT_TARGET_ID") for e in track.findall("Edge")]).value_counts()
        if len(out_deg) and (out_deg.max() > 1 or in_deg.max() > 1):
            frames = pd.to_numeric(spots.loc[ids, "FRAME"], errors="coerce").value_counts() if ids else pd.Series(dtype=int)
            if len(frames) and frames.max() > 1:
                problems.append(Problem("track_branches", "track splits or merges: several spots share a frame "
                                        "(see duplicate_time)", severity="warning", file=str(path), track_id=tid))
    spots["track_id"] = spots["ID"].map(owner)
    lonely = spots["track_id"].isna().to_numpy()
    if lonely.any():
        problems.append(Problem.for_rows("unlinked_spot", "spot belongs to no track: not used",
                                         spots["_row"].to_numpy()[lonely], file=str(path),
                                         extra={"spot_ids": spots["ID"].to_numpy()[lonely][:50].tolist()}))
    raw = spots[~lonely].rename(columns=SPOT_KEYS).reset_index(drop=True).drop(columns=["ID"])
    if time_unit in FRAME_NAMES or raw["t"].isna().all():
        raw = raw.drop(columns=["t"])
        if interval is not None and fps is None:
            fps = 1.0 / interval
        t_unit = "frame"
    else:
        raw = raw.drop(columns=["frame"])
        t_unit = time_unit
    if raw.get("z") is not None and raw["z"].isna().all():
        raw = raw.drop(columns=["z"])
    meta: dict[str, object] = {"source_units": {"length": space_unit, "time": time_unit}}
    if image is not None and image.get("filename"):
        meta["provenance"] = {"image": image.get("filename"), "trackmate_version": root.get("version")}
    return finalize_tracks(raw, meta, problems, file=str(path), source_format="trackmate-xml",
                           length_unit=units or space_unit, pixel_size_um=pixel_size_um, time_unit=t_unit,
                           fps=fps, head_axis_forward=head_axis_forward)
