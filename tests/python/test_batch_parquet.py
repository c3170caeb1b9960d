"""`balloon-sitl --batch`'s `batch.parquet` read by a real Parquet reader (pyarrow): the
columns of `batch.csv` under the same names, one row per run in run order, unsigned run and
seed, the CSV's values at full precision, and nulls where the CSV field is empty."""

from __future__ import annotations

import csv
import math
import subprocess

import pyarrow as pa
import pyarrow.parquet as pq
import pytest


@pytest.mark.timeout(300)
def test_batch_parquet_reads_back_with_pyarrow(balloon_bin, tmp_path, repo_root):
    out = tmp_path / "batch"
    subprocess.run(
        [
            balloon_bin("balloon-sitl"), "mission/profile_event.waypoints", "--in-process",
            "--config", "sim/configs/constant_sun.toml", "--max-time", "8000",
            "--batch", "3", "--seed", "7001", "--no-plots", "--out", out,
        ],
        cwd=repo_root, check=True, capture_output=True, timeout=280,
    )
    table = pq.read_table(out / "batch.parquet")
    with open(out / "batch.csv", newline="") as f:
        rows = list(csv.DictReader(f))

    assert table.num_rows == len(rows) == 3
    assert set(table.column_names) == set(rows[0].keys())
    assert table.schema.field("run").type == pa.uint64()
    assert table.schema.field("seed").type == pa.uint64()
    assert table.schema.field("completed").type == pa.bool_()
    assert table.schema.field("max_dp_pa").type == pa.float64()
    assert table.schema.field("target1_status").type == pa.string()

    data = table.to_pylist()
    for k, (p, c) in enumerate(zip(data, rows)):
        assert p["run"] == k and int(c["run"]) == k
        assert p["seed"] == 7001 + k == int(c["seed"])
        assert str(p["completed"]).lower() == c["completed"]
        # The CSV rounds; the Parquet holds the run's float.
        assert f"{p['max_dp_pa']:.2f}" == c["max_dp_pa"]
        assert 0 < p["max_dp_pa"] < 500
        assert f"{p['sim_time_s']:.1f}" == c["sim_time_s"]
        for t in (1, 2, 3):
            assert p[f"target{t}_status"] == c[f"target{t}_status"]
            for col in (f"target{t}_reached_s", f"target{t}_hold_rms_m"):
                if c[col] == "":
                    assert p[col] is None, (col, p[col])
                else:
                    assert p[col] is not None and math.isfinite(p[col]), col
        # 8000 s: 20 km reached (about 7200 s), the 10 km descent commanded.
        assert p["target1_status"] == "reached"
        assert abs(p["target1_m"] - 20000.0) < 1e-9
