"""coincide.study: the summary and columns against the command line's for the same study,
shards merged into the unsharded study, pandas, progress."""

from __future__ import annotations

import io
import csv

import numpy as np
import pytest

import coincide
from coincide import study

WALL = {"wall_time_s", "runs_per_s"}


def timeless(v):
    if isinstance(v, dict):
        return {k: timeless(x) for k, x in v.items() if k not in WALL}
    if isinstance(v, list):
        return [timeless(x) for x in v]
    return v


def test_repeatability_is_the_clis_study(cli):
    s = study.repeatability(runs=6, spread=1.5, seed=4, progress=False)
    c = cli("study", "repeatability", "--runs", "6", "--spread", "1.5", "--seed", "4", "--format", "json")
    assert c.code == 0, c.stderr
    assert timeless(s.summary) == timeless(c.json())
    c = cli("study", "repeatability", "--runs", "6", "--spread", "1.5", "--seed", "4", "--format", "csv")
    rows = list(csv.DictReader(io.StringIO(c.stdout)))
    assert len(s) == len(rows) == 6
    assert list(s.columns) == list(rows[0].keys())
    for name, col in s.columns.items():
        for value, row in zip(col, rows):
            text = row[name]
            if isinstance(value, (float, np.floating)):
                assert (np.isnan(value) and text == "") or value == float(text), name
            elif isinstance(value, (bool, np.bool_)):
                assert str(bool(value)).lower() == text, name
            else:
                assert str(value) == text, name
    assert s.columns["error_x_um"].dtype == np.float64
    assert s.columns["run"].dtype == np.uint64
    assert "repeatability" in s.summary_text.lower() or s.summary_text


def test_shards_merge_into_the_unsharded_study(tmp_path):
    whole = study.repeatability(runs=5, seed=2, progress=False)
    parts = [study.repeatability(runs=5, seed=2, shard=(i, 2), progress=False) for i in range(2)]
    assert [p.shard for p in parts] == [(0, 2), (1, 2)]
    assert sorted(np.concatenate([p["run"] for p in parts])) == list(range(5))
    merged = study.merge(*parts)
    for name in whole.columns:
        a, b = whole[name], merged[name]
        if a.dtype.kind == "f":
            assert np.array_equal(a, b, equal_nan=True), name
        else:
            assert list(a) == list(b), name
    assert timeless(merged.summary) == timeless(whole.summary)
    # Saved shard files merge the same, and `coincide study merge` reads them.
    files = [p.save(tmp_path) for p in parts]
    assert timeless(study.merge(files).summary) == timeless(whole.summary)
    from_folder = study.merge(tmp_path)
    assert timeless(from_folder.summary) == timeless(whole.summary)
    assert from_folder.kind == "repeatability" and len(from_folder) == 5
    # A shard missing is refused.
    with pytest.raises(coincide.BadInput):
        study.merge(parts[0])


def test_the_progress_callback_follows_the_runs():
    seen = []
    study.repeatability(runs=4, progress=lambda done, total: seen.append((done, total)))
    assert seen and seen[-1] == (4, 4)
    assert all(t == 4 for _, t in seen) and [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_a_callback_that_raises_ends_the_call_with_its_exception():
    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        study.repeatability(runs=3, progress=stop)


def test_to_pandas_is_one_row_per_run():
    pd = pytest.importorskip("pandas")
    s = study.repeatability(runs=3, progress=False)
    df = s.to_pandas()
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns) == list(s.columns) and len(df) == 3
    assert (df["status"] == "ok").all()


def test_sweep_and_tolerance_are_the_clis(cli, tmp_path):
    s = study.sweep("trigger-height", (7.0, 9.0, 1.0), runs=1, progress=False)
    c = cli("study", "sweep", "--param", "trigger-height", "--values", "7.0:9.0:1.0", "--runs", "1", "--format", "json")
    assert c.code == 0, c.stderr
    assert timeless(s.summary) == timeless(c.json())
    assert sorted(set(s["value"])) == [7.0, 8.0, 9.0]
    # Merged from its file, a sweep is still a sweep.
    assert study.merge(s.save(tmp_path)).kind == "sweep"
    t = study.tolerance(runs=4, progress=False)
    c = cli("study", "tolerance", "--runs", "4", "--format", "json")
    assert timeless(t.summary) == timeless(c.json())
    assert len(t) == 4
