#!/usr/bin/env bash
# CI smoke run of every fuzz target (docs/fuzzing.md): installs cargo-fuzz if missing,
# builds all targets, then runs each from its committed seeds (fuzz/seeds/<target>) for a
# fixed number of executions. Any crash, timeout or broken invariant fails the script and
# leaves the input in fuzz/artifacts/<target>/. Needs the nightly toolchain.
#
#   fuzz/run-ci.sh            # every target
#   fuzz/run-ci.sh app parser # some targets
set -euo pipefail
cd "$(dirname "$0")"

if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    cargo install cargo-fuzz --locked --version 0.13.2
fi

# Executions per target: each takes 5-25 s on one core of the development machine.
declare -A RUNS=(
    [parser]=40000
    [decode_stream]=20000
    [table_file]=40000
    [telecommand]=30000
    [upload]=60000
    [emulator]=40000
    [driver]=15000
    [scenario]=8000
    [cta_csv]=60000
    [campaign_json]=40000
    [app_config]=3000
    [app]=2000
)
ORDER=(parser decode_stream table_file telecommand upload emulator driver scenario cta_csv campaign_json app_config app)
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=("${ORDER[@]}")

cargo +nightly fuzz build -O

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for t in "${targets[@]}"; do
    runs=${RUNS[$t]:?"unknown target $t"}
    mkdir -p "$work/$t" "seeds/$t"
    echo "== $t: $runs executions from seeds/$t"
    start=$(date +%s)
    # The working corpus is a scratch copy: the committed seeds never change here.
    dict=()
    [ -f "dict/$t.dict" ] && dict=(-dict="dict/$t.dict")
    status=0
    cargo +nightly fuzz run -O "$t" "$work/$t" "seeds/$t" -- "${dict[@]}" \
        -runs="$runs" -seed=1 -timeout=10 -rss_limit_mb=2048 >"$work/$t.log" 2>&1 || status=$?
    grep -E '^MILESTONE|INITED|DONE|ERROR|panicked|SUMMARY|^ *(left|right)' "$work/$t.log" || true
    echo "   $t: exit $status in $(( $(date +%s) - start )) s"
    [ "$status" -eq 0 ] || exit "$status"
done
