"""LUT format: Parquet round trip, provenance, content hash, refusal of bad tables."""
import json

import jsonschema
import numpy as np
import pyarrow.parquet as pq
import pytest

from spermtrack import lut
from spermtrack.lut.store import LUTError, lut_schema, metadata_key, required_columns

STANDIN = "_lut_helpers:standin_point"


@pytest.fixture(scope="module")
def small_lut(tmp_path_factory):
    path = tmp_path_factory.mktemp("lut") / "small.parquet"
    grids = [lut.Grid("xyz", k=np.pi, B=np.linspace(0, .5, 4), alpha=np.geomspace(1e-3, 1, 5)),
             lut.Grid("kappa", kappa0=np.linspace(0, .6, 3), tau=np.geomspace(1e-3, 20, 4))]
    return lut.build(grids, output=path, workers=1, point_function=STANDIN, progress=False)


def test_round_trip_keeps_data_and_provenance(small_lut):
    again = lut.load(small_lut.path)
    assert again.data.equals(small_lut.data)
    assert again.meta == small_lut.meta
    assert again.families == ["xyz-kpi", "kappa"]
    g = again.grid("kappa")
    assert g.out_of_plane_name == "tau" and np.allclose(g.tau, np.geomspace(1e-3, 20, 4))
    m = again.meta
    for key in ("discretisation", "head", "eps", "package_version", "created", "content_hash", "point_function"):
        assert key in m
    assert m["families"][0]["length_convention"] == "arclength"
    assert m["n_points"] == 20 + 12 and m["n_failed"] == 0
    assert m["columns"]["psi1_deg"] == "deg" and m["columns"]["dT_rot_beats"] == "beat"


def test_metadata_and_columns_follow_declared_schema(small_lut):
    jsonschema.validate(small_lut.meta, lut_schema()["metadata"])
    assert set(required_columns()) <= set(small_lut.data.columns)
    d = small_lut.data
    # the named parameter columns agree with the generic ones, NaN for the other model
    xyz = d[d.model == "xyz"]
    assert np.array_equal(xyz.B, xyz.asymmetry) and xyz.kappa0.isna().all()
    kap = d[d.model == "kappa"]
    assert np.array_equal(kap.tau, kap.out_of_plane) and kap.alpha.isna().all()


def _rewrite(src, dst, mutate_table=None, mutate_meta=None):
    table = pq.read_table(src)
    meta = json.loads(table.schema.metadata[metadata_key()])
    if mutate_table:
        table = mutate_table(table)
    if mutate_meta:
        mutate_meta(meta)
    table = table.replace_schema_metadata({metadata_key(): json.dumps(meta).encode()})
    pq.write_table(table, dst)


def test_modified_value_is_refused(small_lut, tmp_path):
    import pyarrow as pa

    def bump(t):
        col = t.column("psi1_deg").to_numpy().copy()
        col[3] += 0.01
        return t.set_column(t.schema.get_field_index("psi1_deg"), "psi1_deg", pa.array(col))

    bad = tmp_path / "bad.parquet"
    _rewrite(small_lut.path, bad, mutate_table=bump)
    with pytest.raises(LUTError, match="content hash mismatch"):
        lut.load(bad)
    assert lut.load(bad, verify=False) is not None  # explicit opt-out still reads it


def test_dropped_rows_and_edited_metadata_are_refused(small_lut, tmp_path):
    bad = tmp_path / "rows.parquet"
    _rewrite(small_lut.path, bad, mutate_table=lambda t: t.slice(0, len(t) - 1))
    with pytest.raises(LUTError, match="hash mismatch"):
        lut.load(bad)
    bad2 = tmp_path / "meta.parquet"
    _rewrite(small_lut.path, bad2, mutate_meta=lambda m: m["head"].update(a1=0.5))
    with pytest.raises(LUTError, match="hash mismatch"):
        lut.load(bad2)


def test_truncated_file_is_refused(small_lut, tmp_path):
    raw = small_lut.path.read_bytes()
    bad = tmp_path / "cut.parquet"
    bad.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(LUTError, match="truncated or corrupted"):
        lut.load(bad)


def test_unknown_schema_version_is_refused(small_lut, tmp_path):
    bad = tmp_path / "v99.parquet"
    _rewrite(small_lut.path, bad, mutate_meta=lambda m: m.update(schema_version="99"))
    with pytest.raises(LUTError, match="schema version '99' is not supported"):
        lut.load(bad)


def test_plain_parquet_is_not_a_lut(tmp_path):
    import pandas as pd

    p = tmp_path / "plain.parquet"
    pd.DataFrame({"a": [1.0]}).to_parquet(p)
    with pytest.raises(LUTError, match="not a spermtrack LUT"):
        lut.load(p)
    with pytest.raises(FileNotFoundError):
        lut.load(tmp_path / "missing.parquet")


def test_hash_ignores_creation_time_only(small_lut):
    from spermtrack.lut.store import content_hash

    m = dict(small_lut.meta, created="1999-01-01T00:00:00+00:00")
    assert content_hash(small_lut.data, m) == small_lut.meta["content_hash"]
    m["package_version"] = "0.0.0-other"
    assert content_hash(small_lut.data, m) != small_lut.meta["content_hash"]


def test_grid_parsing_and_validation():
    assert np.allclose(lut.parse_axis("0:0.5:11"), np.linspace(0, .5, 11))
    assert np.allclose(lut.parse_axis("1e-3:1:4:log"), [1e-3, 1e-2, 1e-1, 1])
    assert np.allclose(lut.parse_axis("0,0.1,0.3"), [0, .1, .3])
    assert lut.parse_k("3pi") == pytest.approx(3 * np.pi) and lut.parse_k("pi") == pytest.approx(np.pi)
    assert lut.parse_k("7.5") == 7.5
    for bad in ("0:1", "a:b:c", "0:1:3:sqrt", "-1:1:3:log"):
        with pytest.raises(ValueError, match="cannot parse axis"):
            lut.parse_axis(bad)
    with pytest.raises(ValueError, match="strictly increasing"):
        lut.Grid("xyz", B=[0.2, 0.1], alpha=[0.1, 1])
    with pytest.raises(ValueError, match="not a parameter of the xyz-model"):
        lut.Grid("xyz", tau=[1.0, 2.0])
    with pytest.raises(ValueError, match="> 0"):
        lut.Grid("xyz", B=[0, .1], alpha=[0, 1])
    g = lut.Grid("xyz", k=3 * np.pi, B=[0, .1], alpha=[.1, 1])
    assert g.family == "xyz-k3pi" and len(g) == 4 and lut.Grid.from_dict(g.to_dict()).to_dict() == g.to_dict()
    assert sum(len(g) for g in lut.default_grids()) == 4 * 11 * 25


def test_flipped_bytes_anywhere_in_the_data_are_refused(small_lut, tmp_path):
    """Every single-byte corruption of the file is either refused or leaves the content intact."""
    raw = small_lut.path.read_bytes()
    bad = tmp_path / "flip.parquet"
    refused = 0
    positions = range(4, len(raw) - 8, max(1, len(raw) // 60))
    for pos in positions:
        b = bytearray(raw)
        b[pos] ^= 0x5A
        bad.write_bytes(bytes(b))
        try:
            t = lut.load(bad)
        except LUTError:
            refused += 1
            continue
        # accepted only if what it holds is unchanged (bytes of unused statistics, padding, ...)
        assert t.data.equals(small_lut.data) and t.meta == small_lut.meta
    assert refused > 0.5 * len(positions)
