#!/usr/bin/env bash
# The instruction mix of the PIL run: the image built with `--features profile` samples the
# program counter every 20,000 instructions (TIMER1 under -icount shift=0) while the app
# ticks, on the recording tests/pil/run.sh made ($PIL_OUT/recording.bin), and
# tests/pil/profile.py maps the samples to functions. Not part of CI (about a minute);
# the figures of record come from run.sh's build without the sampler.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)
OUT=${PIL_OUT:-$ROOT/target/pil}
IMAGE_DIR=fsw-app/mps2-an386
if [ ! -f "$OUT/recording.bin" ]; then
    echo "no $OUT/recording.bin: run tests/pil/run.sh first" >&2
    exit 1
fi
(cd "$IMAGE_DIR" && PIL_RECORDING="$OUT/recording.bin" \
    cargo build --release -q --bin pil --features profile --target-dir target/profile)
ELF=$IMAGE_DIR/target/profile/thumbv7em-none-eabihf/release/pil
timeout "${PIL_QEMU_TIMEOUT:-600}" qemu-system-arm -machine mps2-an386 -nographic -monitor none \
    -icount shift=0,sleep=off -semihosting-config enable=on,target=native \
    -serial null -serial null -serial null -serial null \
    -serial "file:$OUT/profile-console.txt" -kernel "$ELF"
grep '^PIL-FIGURES' "$OUT/profile-console.txt"
python3 tests/pil/profile.py "$ELF" "$OUT/profile-console.txt" "${PIL_PROFILE_TOP:-20}"
