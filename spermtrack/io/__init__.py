"""Reading, writing and validating track files (the only place that knows file formats).

``read_tracks(path, format="auto", **options) -> Tracks`` and ``write_tracks(tracks, path)``.
See ``data_schema/README.md`` for the canonical format.
"""
from .canonical import read_canonical, sidecar_path, write_tracks
from .read import read_tracks
from .validate import validate

__all__ = ["read_tracks", "write_tracks", "validate", "read_canonical", "sidecar_path"]
