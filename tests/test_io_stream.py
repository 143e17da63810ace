"""Streamed reading (``iter_tracks``): partitions of whole tracks equal to the whole-file read.

Files with several Parquet row groups / CSV chunks, tracks whose rows straddle a row-group or
chunk boundary, bad cells (reported with the row numbers of the original file), a sign flip, a
track out of time order, look-alike ids in different partitions; then ``analyze`` and
``convert`` of the streamed file against the in-memory path, column by column.
"""
import json
from collections import Counter

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from spermtrack.analysis import analyze, analyze_partitions
from spermtrack.io import iter_tracks, read_tracks, write_partitions, write_tracks
from spermtrack.io import stream as stream_mod

from _cli_helpers import invoke
from test_observables_bench import make_population

#: rows per CSV chunk / Parquet batch in these tests: many chunk boundaries inside tracks
CHUNK = 37
ROW_GROUP = 101


@pytest.fixture(autouse=True)
def small_chunks(monkeypatch):
    monkeypatch.setattr(stream_mod, "CHUNK_ROWS", CHUNK)


def _population(n_tracks=7, n_frames=120) -> pd.DataFrame:
    """Tracks of different lengths (none a multiple of the chunk sizes), ids "7" and "7.0" included."""
    tr = make_population(n_tracks, n_frames=n_frames, seed=3)
    df = tr.data
    ids = list(pd.unique(df["track_id"]))
    lengths = {tid: n_frames - 7 * i for i, tid in enumerate(ids)}
    df = df[df.groupby("track_id").cumcount() < df["track_id"].map(lengths)].copy()
    df["track_id"] = df["track_id"].map(dict(zip(ids, ["7", "a", "b", "c", "d", "e", "7.0"][:len(ids)])))
    return df.reset_index(drop=True)


def _dirty(df: pd.DataFrame) -> tuple[pd.DataFrame, dict]:
    """A NaN position and a text cell in track "b", a quaternion sign flip in "c", "d" out of time order."""
    df = df.copy()
    rows_b = np.flatnonzero(df["track_id"].to_numpy() == "b")
    nan_row, text_row = int(rows_b[20]), int(rows_b[40])
    df.loc[nan_row, "x"] = np.nan
    df["y"] = df["y"].astype(object)
    df.loc[text_row, "y"] = "oops"
    flip_row = int(np.flatnonzero(df["track_id"].to_numpy() == "c")[10])
    df.loc[flip_row, ["qw", "qx", "qy", "qz"]] *= -1
    rows_d = np.flatnonzero(df["track_id"].to_numpy() == "d")
    df.iloc[rows_d[[3, 4]]] = df.iloc[rows_d[[4, 3]]].to_numpy()
    return df, {"nan_row": nan_row, "text_row": text_row, "flip_row": flip_row}


def _write(df: pd.DataFrame, path, meta=None):
    if str(path).endswith(".parquet"):
        table = pa.Table.from_pandas(df.astype({"y": str}) if df["y"].dtype == object else df, preserve_index=False)
        pq.write_table(table, path, row_group_size=ROW_GROUP)
    else:
        df.to_csv(path, index=False, float_format="%.17g")
    (path.parent / (path.name + ".meta.json")).write_text(json.dumps(meta or {"fps": 100.0}))
    return path


def _key(p):
    return (p.kind, p.severity, p.track_id, p.rows, p.n_rows, p.column, p.message)


def _assert_same_as_whole(path, rows_per_partition=150, **options):
    whole = read_tracks(path, **options)
    parts = iter_tracks(path, rows_per_partition=rows_per_partition, **options)
    got = list(parts)
    assert len(got) == len(parts) > 2
    ids = [set(p.data["track_id"]) for p in got]
    assert sum(map(len, ids)) == len(set().union(*ids)), "a track was split across partitions"
    if parts.in_order:
        pd.testing.assert_frame_equal(pd.concat([p.data for p in got]), whole.data, check_exact=True)
    else:
        cat = pd.concat([p.data for p in got]).sort_values(["track_id", "t"], kind="stable").reset_index(drop=True)
        pd.testing.assert_frame_equal(cat, whole.data, check_exact=True)
    assert all(p.meta == whole.meta for p in got) and parts.meta == whole.meta
    streamed_problems = parts.problems + [q for p in got for q in p.problems]
    assert Counter(map(_key, streamed_problems)) == Counter(map(_key, whole.problems))
    assert sorted(parts.track_ids) == whole.track_ids
    return parts, got, whole


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_partitions_equal_the_whole_file_with_tracks_straddling_chunks(tmp_path, suffix):
    df = _population()
    path = _write(df, tmp_path / f"tracks{suffix}")
    parts, got, whole = _assert_same_as_whole(path)
    assert parts.streamed and parts.in_order is False  # "7" < "7.0" < "a" in id order, the file has "7.0" last
    # a partition boundary falls inside no track, while row groups / chunks cut through tracks
    starts = np.flatnonzero(df["track_id"].ne(df["track_id"].shift()).to_numpy())
    assert all(a in starts for a, _ in parts.bounds)
    cut = ROW_GROUP if suffix == ".parquet" else CHUNK
    assert sum(b not in set(starts) for b in range(cut, len(df), cut)) >= 3  # tracks straddling row groups / chunks
    # "7" and "7.0" are in different partitions; "7.0" last in the file: rows sorted on import
    assert sorted(p.kind for p in whole.problems) == ["ambiguous_track_id", "rows_reordered"]
    assert {id(p) for p in parts.problems} and {p.kind for p in parts.problems} == {"ambiguous_track_id", "rows_reordered"}


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_problems_name_file_track_and_original_row(tmp_path, suffix):
    df, where = _dirty(_population())
    path = _write(df, tmp_path / f"tracks{suffix}")
    parts, got, whole = _assert_same_as_whole(path, rows_per_partition=100)
    problems = parts.problems + [q for p in got for q in p.problems]
    by_kind = {(p.kind, p.column): p for p in problems}
    missing = by_kind[("missing_value", "x")]
    assert (missing.file, missing.track_id, missing.rows) == (str(path), "b", str(where["nan_row"]))
    text = by_kind[("not_a_number", "y")]
    assert (text.track_id, text.rows) == ("b", str(where["text_row"]))
    assert by_kind[("quaternion_sign", "qw")].track_id == "c"
    assert sum(p.kind == "rows_reordered" for p in problems) == 1  # a note about the file: once
    # the rows are those of the original file, not of the partition holding them
    part_of_b = next(i for i, p in enumerate(got) if "b" in set(p.data["track_id"]))
    assert parts.bounds[part_of_b][0] > 0


def test_interleaved_tracks_are_read_whole_and_cut(tmp_path):
    df = _population().sort_values(["t", "track_id"], kind="stable")  # frame by frame, as trackers write
    path = _write(df, tmp_path / "tracks.csv")
    parts, got, _ = _assert_same_as_whole(path, rows_per_partition=80)
    assert not parts.streamed and parts.in_order


def test_generic_options_and_formats_fall_back_to_the_whole_file(tmp_path):
    path = _write(_population(), tmp_path / "tracks.csv")
    parts = iter_tracks(path, rows_per_partition=100, units="mm")
    assert not parts.streamed
    assert pd.concat([p.data for p in parts])["x"].abs().max() > 500  # mm -> um


def test_analyze_of_partitions_equals_analyze_of_the_whole_file(tmp_path):
    df, _ = _dirty(_population(n_frames=300))
    path = _write(df[df["track_id"] != "7.0"], tmp_path / "tracks.parquet")
    parts = iter_tracks(path, rows_per_partition=600)
    assert parts.streamed and len(parts) >= 3 and parts.in_order
    whole = read_tracks(path)
    expected = analyze(whole, n_boot=10)
    table, problems = analyze_partitions(parts, n_boot=10)
    pd.testing.assert_frame_equal(table, expected, check_exact=True)
    assert table.attrs == expected.attrs
    assert Counter(map(_key, problems)) == Counter(map(_key, whole.problems))


@pytest.mark.parametrize("name", ["casa", "classify"])
def test_casa_and_classify_of_partitions_equal_those_of_the_whole_file(tmp_path, name):
    from spermtrack.casa import casa
    from spermtrack.classify import classify
    from spermtrack.parallel import map_track_partitions

    fn = {"casa": casa, "classify": classify}[name]
    df, _ = _dirty(_population(n_frames=300))
    path = _write(df[df["track_id"] != "7.0"], tmp_path / "tracks.parquet")
    parts = iter_tracks(path, rows_per_partition=600)
    whole = read_tracks(path)
    seen = []
    table, problems = map_track_partitions(fn, parts, progress=lambda d, n: seen.append((d, n)))
    pd.testing.assert_frame_equal(table, fn(whole), check_exact=True)
    assert Counter(map(_key, problems)) == Counter(map(_key, whole.problems))
    assert len(seen) == len(parts) and seen[-1] == (len(whole), len(whole))  # after every partition


def test_infer_asymmetry_of_partitions_equals_that_of_the_whole_file(tmp_path):
    from spermtrack.analysis import infer_asymmetry, infer_asymmetry_partitions

    df, _ = _dirty(_population(n_frames=300))
    path = _write(df[df["track_id"] != "7.0"], tmp_path / "tracks.parquet")
    parts = iter_tracks(path, rows_per_partition=600)
    whole = read_tracks(path)
    obs, res = infer_asymmetry(whole, n_boot=10)
    obs_p, res_p, problems = infer_asymmetry_partitions(parts, n_boot=10)
    pd.testing.assert_frame_equal(obs_p, obs, check_exact=True)
    pd.testing.assert_frame_equal(res_p, res, check_exact=True)
    assert len(res) > len(obs)  # one row per track and model family, in the whole file's order
    assert Counter(map(_key, problems)) == Counter(map(_key, whole.problems))


@pytest.mark.slow
def test_analyze_of_partitions_with_two_workers(tmp_path):
    path = _write(_population(n_tracks=4, n_frames=200), tmp_path / "tracks.parquet")
    expected = analyze(read_tracks(path), n_boot=5)
    table, _ = analyze_partitions(iter_tracks(path, rows_per_partition=150), n_boot=5, n_jobs=2)
    pd.testing.assert_frame_equal(table, expected, check_exact=True)


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_write_partitions_writes_what_write_tracks_writes(tmp_path, suffix):
    df = _population()
    df = df[df["track_id"] != "7.0"]  # ids in order: the file is the whole table's
    src = _write(df, tmp_path / f"in{suffix}")
    parts = iter_tracks(src, rows_per_partition=90)
    assert parts.streamed and parts.in_order
    n_tracks, n_rows, problems = write_partitions(parts, tmp_path / f"streamed{suffix}")
    whole = read_tracks(src)
    write_tracks(whole, tmp_path / f"whole{suffix}")
    assert (n_tracks, n_rows, problems) == (len(whole), len(whole.data), whole.problems)
    a, b = read_tracks(tmp_path / f"streamed{suffix}"), read_tracks(tmp_path / f"whole{suffix}")
    pd.testing.assert_frame_equal(a.data, b.data, check_exact=True)
    for name in (f"streamed{suffix}", f"whole{suffix}"):
        assert (tmp_path / (name + ".meta.json")).exists()
    assert (json.loads((tmp_path / f"streamed{suffix}.meta.json").read_text())
            == json.loads((tmp_path / f"whole{suffix}.meta.json").read_text()))
    if suffix == ".csv":
        assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()


def test_cli_commands_stream_a_large_file(tmp_path, monkeypatch):
    import spermtrack.cli._inputs as inputs

    df = _population(n_frames=200)
    df = df[df["track_id"] != "7.0"]
    src = _write(df, tmp_path / "in.parquet")
    outs = {}
    for mode, min_bytes in (("whole", 10**15), ("streamed", 0)):
        monkeypatch.setattr(inputs, "STREAM_MIN_BYTES", min_bytes)
        monkeypatch.setattr(inputs, "STREAM_ROWS", 250)
        r = invoke("convert", src, "-o", tmp_path / f"{mode}.csv")
        assert r.exit_code == 0, r.stderr
        for command in ("analyze", "casa", "classify", "infer-asymmetry"):
            extra = ["--n-boot", "5"] if command in ("analyze", "infer-asymmetry") else []
            r = invoke(command, src, *extra, "-j", "1", "-o", tmp_path / f"{command}-{mode}.parquet")
            assert r.exit_code in (0, 1), r.stderr
            assert ("partitions" in r.stderr) == (mode == "streamed"), (command, r.stderr)
            outs[mode, command] = r
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()
    for command in ("analyze", "casa", "classify", "infer-asymmetry"):
        assert outs["streamed", command].exit_code == outs["whole", command].exit_code
        streamed = pd.read_parquet(tmp_path / f"{command}-streamed.parquet")
        assert streamed["track_id"].nunique() == df["track_id"].nunique()
        pd.testing.assert_frame_equal(streamed, pd.read_parquet(tmp_path / f"{command}-whole.parquet"),
                                      check_exact=True)


def _tree_rss(pid: int) -> int:
    """Summed resident memory [bytes] of process ``pid`` and its descendants (Linux /proc)."""
    import os

    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        todo += children.get(p, [])
        try:
            with open(f"/proc/{p}/status") as fh:
                total += next(int(ln.split()[1]) * 1024 for ln in fh if ln.startswith("VmRSS:"))
        except (OSError, StopIteration):
            pass
    return total


def _peak(cmd: list[str]) -> tuple[int, float, float, int]:
    """(exit code, peak RSS of the process tree [GiB], wall [s], CPU of the tree [s])."""
    import resource
    import subprocess
    import time

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    peak = 0
    while proc.poll() is None:
        peak = max(peak, _tree_rss(proc.pid))
        time.sleep(0.2)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return proc.returncode, peak / 2**30, time.perf_counter() - t0, cpu


@pytest.mark.slow
def test_bench_peak_memory_of_convert_and_analyze(tmp_path):
    """Peak memory of ``convert`` and ``analyze --jobs 2`` of ``SPERMTRACK_BENCH_TRACKS`` (default 10⁴) x 2,000 frames.

    Issue 16: below 4 GB for 2 x 10⁷ rows. The file is 500 tracks of
    :func:`make_population` repeated under new ids (written block by block). Prints the peak
    resident memory of the command's process tree (workers included), wall and CPU time.
    """
    import os
    import sys

    if not os.path.isdir("/proc"):
        pytest.skip("needs /proc")
    n = int(os.environ.get("SPERMTRACK_BENCH_TRACKS", "10000"))
    block = make_population(min(n, 500), n_frames=2000)
    path = tmp_path / "population.parquet"
    writer = None
    for r in range(-(-n // len(block))):
        df = block.data.assign(track_id=block.data["track_id"].str.replace("cell", f"b{r:03d}_"))
        table = pa.Table.from_pandas(df, preserve_index=False)
        writer = writer or pq.ParquetWriter(path, table.schema)
        writer.write_table(table)
    assert writer is not None
    writer.close()
    (tmp_path / "population.parquet.meta.json").write_text(json.dumps(block.meta))
    spermtrack = [sys.executable, "-m", "spermtrack"]
    lines = []
    for name, args in (("convert", ["convert", path, "-o", tmp_path / "out.parquet"]),
                       ("analyze --jobs 2", ["analyze", tmp_path / "out.parquet", "--jobs", "2",
                                             "-o", tmp_path / "obs.parquet"])):
        code, gib, wall, cpu = _peak(spermtrack + [str(a) for a in args])
        lines.append(f"{name:<18} peak {gib:5.2f} GiB  {wall:7.1f} s wall  {cpu:7.1f} s CPU (exit {code})")
        assert code in (0, 1), lines[-1]
        assert gib < 4.0, lines[-1]
    print(f"\n{n} tracks x 2000 frames ({n * 2000} rows)\n" + "\n".join(lines))
    assert len(pd.read_parquet(tmp_path / "obs.parquet", columns=["track_id"])) == n
