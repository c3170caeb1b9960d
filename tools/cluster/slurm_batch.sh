#!/usr/bin/env bash
# A Monte Carlo batch of balloon-sitl as a Slurm job array: one array task per shard, then
# one merge job that runs after every shard finished (docs/performance.md, "Batches on a
# cluster").
#
#   tools/cluster/slurm_batch.sh            # submits both jobs (edit the settings below)
#
# Each array task runs `balloon-sitl ... --batch $RUNS --shard $SLURM_ARRAY_TASK_ID/$SHARDS`:
# the shard index is Slurm's array index, 0-based (`--array=0-(SHARDS-1)`), and the seed of
# every run is the one it has in the unsharded batch, so the merge equals `--batch $RUNS`
# flown on one machine. The shards write to $OUT/shard-$INDEX; the merge writes $OUT/merged.
# Needs the release binary on a filesystem every node sees (cargo build --release -p balloon-sitl).
set -euo pipefail

# --- settings ---------------------------------------------------------------------------
REPO=${REPO:-$(cd "$(dirname "$0")/../.." && pwd)}   # the checkout (missions, configs)
BIN=${BIN:-$REPO/target/release/balloon-sitl}
OUT=${OUT:-$REPO/out/batch-slurm}                    # shared filesystem
RUNS=${RUNS:-1000}                                   # the whole batch (--batch)
SHARDS=${SHARDS:-10}                                 # array tasks, in [1, RUNS]
SEED=${SEED:-7001}                                   # first seed: run k flies SEED + k
CPUS=${CPUS:-4}                                      # cores per task (--jobs)
MISSION=${MISSION:-mission/profile_event.waypoints}
ARGS=${ARGS:---config sim/configs/constant_sun.toml --max-time 40000}
# ------------------------------------------------------------------------------------------

mkdir -p "$OUT/logs"
array_job=$(sbatch --parsable \
    --job-name=balloon-batch \
    --array="0-$((SHARDS - 1))" \
    --cpus-per-task="$CPUS" \
    --time=02:00:00 \
    --output="$OUT/logs/shard-%a.log" \
    --chdir="$REPO" \
    --wrap="$BIN $MISSION --in-process $ARGS --batch $RUNS --seed $SEED --jobs $CPUS --shard \${SLURM_ARRAY_TASK_ID}/$SHARDS --no-plots --out $OUT/shard-\${SLURM_ARRAY_TASK_ID}")
echo "submitted the shards: job array $array_job (tasks 0-$((SHARDS - 1)))"

shard_dirs=$(for i in $(seq 0 $((SHARDS - 1))); do printf '%s ' "$OUT/shard-$i"; done)
merge_job=$(sbatch --parsable \
    --job-name=balloon-merge \
    --dependency="afterok:$array_job" \
    --cpus-per-task=1 \
    --time=00:10:00 \
    --output="$OUT/logs/merge.log" \
    --chdir="$REPO" \
    --wrap="$BIN merge $shard_dirs --out $OUT/merged")
echo "submitted the merge: job $merge_job (after every shard succeeded) -> $OUT/merged"
