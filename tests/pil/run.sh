#!/usr/bin/env bash
# Processor-in-the-loop on QEMU's mps2-an386 (Cortex-M4F), issue 16:
#   1. record a SIL run's app<->sensor exchange (pil-host record: boot, handshake, Acquire,
#      Track, a power cycle) and the SIL's telemetry;
#   2. replay it on the host build (pil-host replay) -> host telemetry;
#   3. build the flight image with the recording embedded, run it under
#      `qemu-system-arm -icount shift=0` (1 ns of virtual time per instruction) -> target
#      telemetry on UART0, figures on UART4;
#   4. decode both with `ground`, require the target's telemetry bit-identical to the host's
#      (and the host replay's to the SIL run's), and print the figures against the budgets.
# Last line: `PIL mps2-an386 key=value ... telemetry=match|differ`. Exit non-zero on differ,
# on a QEMU failure or a replay divergence, and, with PIL_ENFORCE_BUDGETS=1, on a figure
# over its budget (on by default since 2026-12-18, when every figure met its budget;
# PIL_ENFORCE_BUDGETS=0 reports without failing).
#
# Knobs: PIL_SCENARIO (scenarios/power-cycles.toml), PIL_SECONDS (75), PIL_OUT (target/pil),
# PIL_QEMU_TIMEOUT (300 s), PIL_ENFORCE_BUDGETS (1).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)
SCENARIO=${PIL_SCENARIO:-scenarios/power-cycles.toml}
SIM_SECONDS=${PIL_SECONDS:-75}
OUT=${PIL_OUT:-$ROOT/target/pil}
QEMU_TIMEOUT=${PIL_QEMU_TIMEOUT:-300}
IMAGE_DIR=fsw-app/mps2-an386
ELF=$IMAGE_DIR/target/thumbv7em-none-eabihf/release/pil

# Budgets (issue 16, "Targets").
BUDGET_NAV_MEAN=300000
BUDGET_NAV_MAX=400000
BUDGET_WORST_TICK=1500000
BUDGET_STACK=16384
BUDGET_STATIC_RAM=16384
BUDGET_FLASH=262144

if ! rustup target list --installed | grep -qx thumbv7em-none-eabihf; then
    rustup target add thumbv7em-none-eabihf
fi
if ! command -v qemu-system-arm >/dev/null; then
    apt-get update && apt-get install -y qemu-system-arm
fi
if ! command -v readelf >/dev/null; then
    apt-get update && apt-get install -y binutils
fi

mkdir -p "$OUT"
# The host tools in the test profile's build (`cargo test --workspace` in .ci/run has built
# nearly all of it): the host replay is then a third build of the same code, unoptimised
# where the target's is LTO'd, and must still give the same bytes.
HOST=target/debug
echo "== host tools (pil-host, ground)"
cargo build -q -p pil-host -p ground
echo "== record $SCENARIO, $SIM_SECONDS s"
"$HOST/pil-host" record --scenario "$SCENARIO" --seconds "$SIM_SECONDS" \
    --out "$OUT/recording.bin" --telemetry "$OUT/sil.tm"
echo "== host replay"
"$HOST/pil-host" replay "$OUT/recording.bin" --out "$OUT/host.tm"
echo "== flight image (thumbv7em-none-eabihf)"
(cd "$IMAGE_DIR" && PIL_RECORDING="$OUT/recording.bin" cargo build --release -q --bin pil)

echo "== QEMU mps2-an386 -icount shift=0"
rm -f "$OUT/target.tm" "$OUT/console.txt"
start=$(date +%s)
qemu_rc=0
timeout "$QEMU_TIMEOUT" qemu-system-arm -machine mps2-an386 -nographic -monitor none \
    -icount shift=0,sleep=off -semihosting-config enable=on,target=native \
    -serial "file:$OUT/target.tm" -serial null -serial null -serial null \
    -serial "file:$OUT/console.txt" -kernel "$ELF" || qemu_rc=$?
echo "QEMU exit $qemu_rc after $(($(date +%s) - start)) s"
cat "$OUT/console.txt" 2>/dev/null || true

# One figure from the image's `PIL-FIGURES key=value ...` console line (empty if absent).
figure() {
    { grep '^PIL-FIGURES' "$OUT/console.txt" 2>/dev/null || true; } | tr ' ' '\n' |
        sed -n "s/^$1=//p" | head -1
}
# Sum of the sizes of the named ELF sections.
section_bytes() {
    local total=0 size
    for size in $(readelf -S -W "$ELF" | sed 's/^ *\[ *[0-9]*\] *//' |
        awk -v want=" $* " 'index(want, " " $1 " ") { print $5 }'); do
        total=$((total + 16#$size))
    done
    echo "$total"
}
FLASH=$(section_bytes .vector_table .text .rodata .data)
STATIC_RAM=$(section_bytes .data .bss .uninit)

echo "== decode (ground) and compare"
status=0
for side in host target; do
    "$HOST/ground" decode "$OUT/$side.tm" --format csv --out "$OUT/$side.csv" --strict \
        2>"$OUT/$side.decode.txt" || { echo "ground decode of $side telemetry failed:"; status=1; }
    echo "$side: $(head -n 1 "$OUT/$side.decode.txt" | sed "s/^summary: //"), $(grep -c "" "$OUT/$side.csv") CSV rows"
done
telemetry=differ
if [ "$qemu_rc" -eq 0 ] && cmp -s "$OUT/host.tm" "$OUT/target.tm" && cmp -s "$OUT/sil.tm" "$OUT/host.tm"; then
    telemetry=match
else
    cmp "$OUT/sil.tm" "$OUT/host.tm" || echo "host replay differs from the recorded SIL run"
    cmp "$OUT/host.tm" "$OUT/target.tm" || true
    diff "$OUT/host.csv" "$OUT/target.csv" | head -n 20 || true
    status=1
fi
if [ "$qemu_rc" -ne 0 ]; then
    echo "QEMU failed (exit $qemu_rc; 124 is the $QEMU_TIMEOUT s timeout)"
    status=1
fi

NAV_MEAN=$(figure nav_cycle_mean_insns)
NAV_MAX=$(figure nav_cycle_max_insns)
WORST=$(figure worst_tick_insns)
STACK=$(figure stack_bytes)
over=()
check() { # name value budget
    if [ -z "$2" ]; then
        over+=("$1=missing")
    elif [ "$2" -gt "$3" ]; then
        over+=("$1=$2>$3")
    fi
}
check nav_cycle_mean_insns "$NAV_MEAN" $BUDGET_NAV_MEAN
check nav_cycle_max_insns "$NAV_MAX" $BUDGET_NAV_MAX
check worst_tick_insns "$WORST" $BUDGET_WORST_TICK
check stack_bytes "$STACK" $BUDGET_STACK
check static_ram_bytes "$STATIC_RAM" $BUDGET_STATIC_RAM
check flash_bytes "$FLASH" $BUDGET_FLASH
if [ ${#over[@]} -gt 0 ]; then
    echo "over budget: ${over[*]}"
    if [ "${PIL_ENFORCE_BUDGETS:-1}" = 1 ]; then
        status=1
    else
        echo "(budgets reported, not enforced: PIL_ENFORCE_BUDGETS=0)"
    fi
else
    echo "every figure within its budget"
fi

echo "PIL mps2-an386 nav_cycle_mean_insns=${NAV_MEAN:-0} nav_cycle_max_insns=${NAV_MAX:-0} worst_tick_insns=${WORST:-0} stack_bytes=${STACK:-0} static_ram_bytes=$STATIC_RAM flash_bytes=$FLASH telemetry=$telemetry"
exit $status
