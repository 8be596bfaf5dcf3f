#!/usr/bin/env bash
# A longer fuzzing campaign, one target at a time (the machine is shared): each target
# runs from its committed seeds into fuzz/corpus/<target> for SECONDS (or -runs=N with
# RUNS=N), logging to fuzz/corpus/<target>.log; docs/fuzzing.md records the figures.
#
#   fuzz/campaign.sh 300 app driver     # five minutes each for two targets
#   RUNS=100000000 fuzz/campaign.sh 0 parser   # the issue's 10^8 executions
set -euo pipefail
cd "$(dirname "$0")"
seconds=${1:?"usage: campaign.sh SECONDS TARGET..."}
shift
cargo +nightly fuzz build -O
for t in "$@"; do
    mkdir -p "corpus/$t" "seeds/$t"
    limit=(-max_total_time="$seconds")
    [ -n "${RUNS:-}" ] && limit=(-runs="$RUNS")
    dict=()
    [ -f "dict/$t.dict" ] && dict=(-dict="dict/$t.dict")
    echo "== $t"
    cargo +nightly fuzz run -O "$t" "corpus/$t" "seeds/$t" -- "${limit[@]}" "${dict[@]}" \
        -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 >"corpus/$t.log" 2>&1
    grep -E '^MILESTONE|DONE|stat::number_of_executed_units' "corpus/$t.log" || true
done
