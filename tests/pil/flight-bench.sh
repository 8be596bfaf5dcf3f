#!/usr/bin/env bash
# The `flight` image in QEMU, in real time (no -icount), against two emulated Northstars on
# pseudo-terminals (fsw-app's pty bench, docs/bench.md) wired to the board's UART1 and
# UART2: the board module's sensor UARTs, baud switches (QEMU passes the UART divider to
# the pty's termios), SysTick pacing, telemetry UART and watchdog on the real protocol.
# Timing depends on the host (QEMU runs the double-precision app at host speed), so this is
# a smoke test, not a figure: it requires both sensors configured and Track reached.
# FLIGHT_SECONDS (40) of run; not part of CI by default (about 2 min with the builds).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)
OUT=${PIL_OUT:-$ROOT/target/pil}
RUN_S=${FLIGHT_SECONDS:-40}
IMAGE_DIR=fsw-app/mps2-an386
ELF=$IMAGE_DIR/target/thumbv7em-none-eabihf/release/flight
mkdir -p "$OUT"

cargo build --release -q -p ground
cargo test --release -q -p fsw-app --test pty_bench --no-run
(cd "$IMAGE_DIR" && cargo build --release -q --bin flight)

BENCH_SECONDS=$((RUN_S + 15)) cargo test --release -q -p fsw-app --test pty_bench -- \
    --ignored --nocapture >"$OUT/bench.log" 2>&1 &
bench=$!
trap 'pkill -P "$bench" 2>/dev/null; kill "$bench" 2>/dev/null || true' EXIT
for _ in $(seq 60); do
    grep -q '^emulated sensors on' "$OUT/bench.log" && break
    sleep 1
done
read -r pty0 pty1 < <(sed -n 's/^emulated sensors on \(\S*\) and \(\S*\) for.*/\1 \2/p' "$OUT/bench.log")
if [ -z "${pty1:-}" ]; then
    echo "the pty bench did not start:"; cat "$OUT/bench.log"; exit 1
fi
echo "== flight image on $pty0, $pty1 for $RUN_S s"
rm -f "$OUT/flight.tm" "$OUT/flight-console.txt"
timeout "$RUN_S" qemu-system-arm -machine mps2-an386 -nographic -monitor none \
    -semihosting-config enable=on,target=native -serial "file:$OUT/flight.tm" \
    -chardev "serial,id=s0,path=$pty0" -serial chardev:s0 \
    -chardev "serial,id=s1,path=$pty1" -serial chardev:s1 \
    -serial null -serial "file:$OUT/flight-console.txt" -kernel "$ELF" || true
cat "$OUT/flight-console.txt"
target/release/ground decode "$OUT/flight.tm" --format csv --out "$OUT/flight.csv"
# Driver event 0x0201 (configured) per sensor; housekeeping mode 2 (Track).
configured=$(grep -c ',Event,.*,code,513$' "$OUT/flight.csv" || true)
track=$(grep -c ',Housekeeping,.*,mode,2$' "$OUT/flight.csv" || true)
echo "sensors configured: $configured, housekeeping packets in Track: $track"
if [ "$configured" -lt 2 ] || [ "$track" -lt 1 ]; then
    echo "flight bench FAILED"; exit 1
fi
echo "flight bench passed"
