"""Reading, writing and validating track files (the only place that knows file formats).

``read_tracks(path, format="auto", **options) -> Tracks`` and ``write_tracks(tracks, path)``;
``validate(tracks_or_path) -> list[Problem]``; ``iter_tracks(path, rows_per_partition=...)``
reads a large file as partitions of whole tracks (memory of one partition, :mod:`.stream`). One importer per module:

==================  ===========================================  =========================
format              files                                        function
==================  ===========================================  =========================
``canonical``       ``.csv`` / ``.parquet`` + ``.meta.json``     :func:`read_canonical`
``generic``         any CSV/TSV + column map                     :func:`read_generic`, :func:`from_dataframe`
``trackmate-csv``   TrackMate spots CSV (1-4 header rows)        :func:`read_trackmate_csv`
``trackmate-xml``   TrackMate XML                                :func:`read_trackmate_xml`
``trackpy``         ``x, y[, z], frame, particle``               :func:`read_trackpy`, :func:`from_trackpy`
``mat``             MATLAB v4-v7 ``.mat``                        :func:`read_mat`
``spermq-mf``       ``*_coordX/Y/Z.txt`` flagellum centreline    :func:`read_spermq`
==================  ===========================================  =========================

See ``data_schema/README.md`` for the canonical format.
"""
from .canonical import read_canonical, read_sidecar, sidecar_path, write_partitions, write_tracks
from .generic import from_dataframe, read_generic
from .matlab import read_mat
from .read import FORMATS, detect_format, read_tracks
from .spermq import read_spermq
from .stream import TrackPartitions, iter_tracks
from .trackmate_csv import read_trackmate_csv
from .trackmate_xml import read_trackmate_xml
from .trackpy import from_trackpy, read_trackpy
from .validate import validate

__all__ = ["read_tracks", "write_tracks", "validate", "detect_format", "FORMATS", "read_canonical",
           "read_sidecar", "sidecar_path", "read_generic", "from_dataframe", "read_trackmate_csv",
           "read_trackmate_xml", "read_trackpy", "from_trackpy", "read_mat", "read_spermq",
           "iter_tracks", "TrackPartitions", "write_partitions"]
