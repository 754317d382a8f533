#!/usr/bin/env bash
# The small study (config/ci.yaml) through the project's SLURM profile on a local single-node
# SLURM, checked against a local run of the same study (what .ci/run does; as root, in the
# repository, with the virtual environment active and `pip install -e ".[slurm]"` done):
#
#   bash workflow/profiles/slurm/local/run-small-study.sh [LOCAL_RESULTS]
#
# 1. starts SLURM with start.sh (installs it on the first run) and, on exit (also on failure or
#    Ctrl-C), stops the daemons it started with stop.sh; a SLURM that was already running is
#    left running;
# 2. runs `snakemake --profile workflow/profiles/slurm --workflow-profile
#    workflow/profiles/slurm/local --configfile config/ci.yaml .../results.yaml` into
#    results-ci-slurm/ (from scratch), stopped after SLURM_STUDY_TIMEOUT seconds (default 1200);
# 3. prints `sacct` of the run's SLURM jobs and fails unless every one is COMPLETED;
# 4. compares every table and Parquet artefact with LOCAL_RESULTS (default results-ci, the local
#    small run), wall-clock columns aside (compare_results.py).
set -euo pipefail
cd "$(dirname "$0")/../../../.."
HERE=workflow/profiles/slurm/local
LOCAL=${1:-results-ci}
OUT=results-ci-slurm
TIMEOUT=${SLURM_STUDY_TIMEOUT:-1200}
STATE=${SLURM_LOCAL_STATE:-/tmp/airpath-slurm}
export USER=${USER:-$(id -un)}   # the plugin reads $USER (unset in some containers)
t0=$(date +%s)
say() { printf '[slurm-study %3ds] %s\n' "$(( $(date +%s) - t0 ))" "$*"; }

[ -d "$LOCAL" ] || { say "no local results $LOCAL: run the small study first"; exit 1; }
python -c "import snakemake_executor_plugin_slurm" 2>/dev/null \
    || { say "the SLURM executor plugin is missing: pip install -e \".[slurm]\""; exit 1; }

if [ -n "$(ls -A "$STATE/pids" 2>/dev/null)" ]; then
    say "SLURM daemons recorded in $STATE/pids are running already: they are left running"
else
    trap 'say "stopping the SLURM daemons started here"; bash "$HERE/stop.sh"' EXIT
    trap 'exit 130' INT
    trap 'exit 143' TERM            # (the EXIT trap runs on these too)
fi
bash "$HERE/start.sh"
say "SLURM up"

rm -rf "$OUT"
log=$(mktemp /tmp/airpath-slurm-study.XXXXXX.log)
say "running the small study through workflow/profiles/slurm (log: $log)"
s=$(date +%s)
set +e
timeout --signal=INT --kill-after=60 "$TIMEOUT" \
    snakemake --profile workflow/profiles/slurm --workflow-profile "$HERE" \
    --configfile config/ci.yaml "$HERE/results.yaml" > "$log" 2>&1
rc=$?
set -e
took=$(( $(date +%s) - s ))
grep -E "^airpath:|SLURM run ID|has been submitted|steps \(|Error|error:|Exiting" "$log" \
    | sed 's/ (log: .*//' || true
run_id=$(sed -n 's/^SLURM run ID: //p' "$log" | head -n 1)
if [ -n "$run_id" ]; then
    say "sacct of the run's SLURM jobs (job name $run_id):"
    sacct -X --name "$run_id" --starttime now-1days \
        -o JobID%6,Comment%42,State%10,Elapsed,AllocCPUS%5,ReqMem%8,Start%19,End%19
fi
if [ "$rc" -ne 0 ]; then
    [ "$rc" -eq 124 ] && say "the study did not finish within ${TIMEOUT}s"
    say "snakemake failed ($rc) after ${took}s; last lines of $log:"
    tail -n 40 "$log"
    ls .snakemake/slurm_logs >/dev/null 2>&1 && find .snakemake/slurm_logs -name '*.log' \
        -newer "$log" -size +0 -exec sh -c 'echo "--- $1"; tail -n 20 "$1"' _ {} \; | tail -n 80
    exit 1
fi
[ -n "$run_id" ] || { say "no SLURM run ID in $log: did the jobs go through SLURM?"; exit 1; }
states=$(sacct -X -n -P --name "$run_id" --starttime now-1days -o State | sort | uniq -c)
njobs=$(sacct -X -n -P --name "$run_id" --starttime now-1days -o JobID | wc -l)
say "SLURM job states: $(echo "$states" | xargs)"
if [ "$njobs" -eq 0 ] || echo "$states" | grep -qv " COMPLETED$"; then
    say "not every SLURM job of the run COMPLETED"
    exit 1
fi
grep -q "steps (100%) done" "$log" || { say "Snakemake did not finish every step"; exit 1; }
say "small study through SLURM: $(grep -o '[0-9]* of [0-9]* steps (100%) done' "$log" | tail -n 1), $njobs SLURM jobs, ${took}s"

say "comparing $OUT with $LOCAL"
python "$HERE/compare_results.py" "$LOCAL" "$OUT"
say "done"
