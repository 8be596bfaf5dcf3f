#!/usr/bin/env bash
# Columnar decode speed: `ground decode --format parquet` against ccsdspy on the same file
# of at least 300 MB of SIL telemetry (the case study's telemetry.bin repeated; the
# decoder reports the repeats as counter resets). Everything lives under target/ and is
# never committed. Wall-clock figures on a shared machine: run it when the machine is
# quiet, and read the peak memory beside the time.
#
# usage: bash ground/benches/parquet_vs_ccsdspy.sh [MIN_MB]   (default 300)
set -euo pipefail
cd "$(dirname "$0")/../.."

MIN_MB=${1:-300}
WORK=target/bench-decode
VENV=${CCSDSPY_VENV:-target/py-ccsdspy}
PY="$VENV/bin/python"
mkdir -p "$WORK"

if ! "$PY" -c "import ccsdspy" 2>/dev/null; then
    echo "== installing ccsdspy 2.0.1 into $VENV"
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet --disable-pip-version-check "ccsdspy==2.0.1" "numpy==2.4.6"
fi

echo "== building (release)"
cargo build --quiet --release -p ground -p fsw-app --bins
BIN=target/release

if [ ! -s "$WORK/run/telemetry.bin" ]; then
    "$BIN/fsw-app" sil --out "$WORK/run" > /dev/null
fi
ONE=$(stat -c %s "$WORK/run/telemetry.bin")
COPIES=$(( (MIN_MB * 1000000 + ONE - 1) / ONE ))
BIG="$WORK/tm-${MIN_MB}MB.bin"
if [ "$(stat -c %s "$BIG" 2>/dev/null || echo 0)" -ne $(( ONE * COPIES )) ]; then
    echo "== writing $BIG ($COPIES copies of $ONE bytes)"
    : > "$BIG"
    for _ in $(seq "$COPIES"); do cat "$WORK/run/telemetry.bin" >> "$BIG"; done
fi
BYTES=$(stat -c %s "$BIG")
"$BIN/ground" export --format ccsdspy --out "$WORK/relnav_ccsdspy.py"

# Wall seconds, CPU seconds (user + system) and peak resident MB of a command, from GNU
# time. On a loaded machine the CPU seconds are the steadier figure.
measure() {
    /usr/bin/time -f "%e %U %S %M" -o "$WORK/time.txt" "$@" > /dev/null 2> "$WORK/stderr.txt"
    read -r secs user sys kb < "$WORK/time.txt"
    echo "$secs $(awk -v u="$user" -v s="$sys" 'BEGIN { printf "%.2f", u + s }') $(( kb / 1024 ))"
}

rate() { awk -v b="$BYTES" -v s="$1" 'BEGIN { printf "%.0f", b / 1e6 / s }'; }

echo "== decoding $(( BYTES / 1000000 )) MB"
rm -rf "$WORK/pq"
read -r pq_s pq_c pq_mb < <(measure "$BIN/ground" decode "$BIG" --framing ccsds --format parquet --out "$WORK/pq")
read -r wc_s wc_c wc_mb < <(measure "$BIN/ground" decode "$BIG" --framing ccsds --format wide-csv --out "$WORK/csv")
read -r js_s js_c js_mb < <(measure "$BIN/ground" decode "$BIG" --framing ccsds --format jsonl --out /dev/null)
read -r cp_s cp_c cp_mb < <(measure "$PY" ground/benches/ccsdspy_decode.py "$WORK/relnav_ccsdspy.py" "$BIG")

printf "%-28s %8s %8s %8s %9s %8s\n" "decoder" "wall s" "MB/s" "cpu s" "MB/cpu-s" "peak MB"
row() { printf "%-28s %8s %8s %8s %9s %8s\n" "$1" "$2" "$(rate "$2")" "$3" "$(rate "$3")" "$4"; }
row "ground --format parquet" "$pq_s" "$pq_c" "$pq_mb"
row "ground --format wide-csv" "$wc_s" "$wc_c" "$wc_mb"
row "ground --format jsonl" "$js_s" "$js_c" "$js_mb"
row "ccsdspy 2.0.1 (all APIDs)" "$cp_s" "$cp_c" "$cp_mb"
awk -v a="$cp_s" -v b="$pq_s" -v c="$cp_c" -v d="$pq_c" \
    'BEGIN { printf "parquet vs ccsdspy: %.1fx wall, %.1fx cpu\n", a / b, c / d }'
uptime
