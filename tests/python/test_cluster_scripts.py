"""`tools/cluster/slurm_batch.sh` run end to end against a stand-in `sbatch` (no Slurm here):
the stand-in runs each array task's `--wrap` command with its `SLURM_ARRAY_TASK_ID`, then the
merge job's. The merged batch must equal the same batch flown unsharded, so the script's
quoting, its shard arguments and its merge command are what the test checks."""

from __future__ import annotations

import os
import stat
import subprocess

import pytest

FAKE_SBATCH = r"""#!/usr/bin/env bash
# Stand-in for sbatch: runs the --wrap command now, once per array index.
set -euo pipefail
array="" wrap="" chdir="."
for a in "$@"; do
  case "$a" in
    --array=*) array="${a#--array=}" ;;
    --wrap=*) wrap="${a#--wrap=}" ;;
    --chdir=*) chdir="${a#--chdir=}" ;;
  esac
done
echo "$*" >> "$FAKE_SBATCH_LOG"
cd "$chdir"
if [[ -n "$array" ]]; then
  for i in $(seq "${array%-*}" "${array#*-}"); do
    SLURM_ARRAY_TASK_ID=$i bash -c "$wrap" >/dev/null
  done
else
  bash -c "$wrap" >/dev/null
fi
echo $RANDOM
"""


@pytest.mark.timeout(600)
def test_the_slurm_script_shards_and_merges_into_the_whole_batch(balloon_bin, tmp_path, repo_root):
    fake_bin = tmp_path / "fake-bin"
    fake_bin.mkdir()
    sbatch = fake_bin / "sbatch"
    sbatch.write_text(FAKE_SBATCH)
    sbatch.chmod(sbatch.stat().st_mode | stat.S_IEXEC)
    log = tmp_path / "sbatch.log"
    args = "--config sim/configs/constant_sun.toml --max-time 8000"
    env = dict(
        os.environ,
        PATH=f"{fake_bin}:{os.environ['PATH']}",
        FAKE_SBATCH_LOG=str(log),
        REPO=str(repo_root),
        BIN=str(balloon_bin("balloon-sitl")),
        OUT=str(tmp_path / "out"),
        RUNS="4",
        SHARDS="3",
        SEED="7001",
        CPUS="1",
        ARGS=args,
    )
    subprocess.run(["bash", repo_root / "tools" / "cluster" / "slurm_batch.sh"], env=env, check=True, timeout=580)

    submitted = log.read_text().splitlines()
    assert len(submitted) == 2, submitted
    assert "--array=0-2" in submitted[0]
    assert "--dependency=afterok:" in submitted[1]
    for i in range(3):
        assert (tmp_path / "out" / f"shard-{i}" / "batch.json").exists()

    whole = tmp_path / "whole"
    subprocess.run(
        [balloon_bin("balloon-sitl"), "mission/profile_event.waypoints", "--in-process", *args.split(),
         "--batch", "4", "--seed", "7001", "--no-plots", "--out", whole],
        cwd=repo_root, check=True, capture_output=True, timeout=280,
    )
    merged = tmp_path / "out" / "merged"
    for name in ("batch.csv", "batch.parquet", "batch.json", "batch_report.json"):
        assert (merged / name).read_bytes() == (whole / name).read_bytes(), name
