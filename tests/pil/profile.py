#!/usr/bin/env python3
"""The instruction mix of a PIL run from the image's sampled program counters.

Usage: profile.py ELF CONSOLE [TOP]
  ELF      the `pil` image built with `--features profile` (symbols from `readelf -sW`)
  CONSOLE  its UART4 output (`PIL-SAMPLE pc` lines)
Prints the share of samples (= of instructions, under -icount shift=0) per function and the
soft-float routines together (the function executing; callers would need a stack walk).
"""
import bisect
import collections
import subprocess
import sys

# compiler-builtins' software double-precision routines (the M4F's FPU is single only).
SOFT_FLOAT = {
    "__adddf3": "add", "__aeabi_dadd": "add", "__subdf3": "add", "__aeabi_dsub": "add",
    "__aeabi_drsub": "add", "__muldf3": "multiply", "__aeabi_dmul": "multiply",
    "__divdf3": "divide", "__aeabi_ddiv": "divide", "__aeabi_dcmplt": "compare",
    "__aeabi_dcmple": "compare", "__aeabi_dcmpgt": "compare", "__aeabi_dcmpge": "compare",
    "__aeabi_dcmpeq": "compare", "__aeabi_dcmpun": "compare", "__ledf2": "compare",
    "__gedf2": "compare", "__eqdf2": "compare", "__nedf2": "compare", "__ltdf2": "compare",
    "__gtdf2": "compare", "__unorddf2": "compare", "__aeabi_cdcmple": "compare",
    "__aeabi_cdrcmple": "compare", "__aeabi_cdcmpeq": "compare",
    "__aeabi_i2d": "convert", "__aeabi_ui2d": "convert", "__aeabi_l2d": "convert",
    "__aeabi_ul2d": "convert", "__aeabi_d2iz": "convert", "__aeabi_d2uiz": "convert",
    "__aeabi_d2lz": "convert", "__aeabi_d2ulz": "convert", "__aeabi_f2d": "convert",
    "__aeabi_d2f": "convert", "__extendsfdf2": "convert", "__truncdfsf2": "convert",
    "__floatsidf": "convert", "__floatunsidf": "convert", "__fixdfsi": "convert",
}


def symbols(elf):
    out = subprocess.run(["readelf", "-sW", "--demangle", elf], check=True,
                         capture_output=True, text=True).stdout
    table = []
    for line in out.splitlines():
        f = line.split(None, 7)
        if len(f) == 8 and f[3] == "FUNC" and int(f[2]) > 0:
            start = int(f[1], 16) & ~1
            table.append((start, start + int(f[2]), f[7]))
    table.sort()
    return table


def lookup(table, starts, addr):
    addr &= ~1
    i = bisect.bisect_right(starts, addr) - 1
    if i >= 0 and table[i][0] <= addr < table[i][1]:
        return table[i][2]
    return "?"


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    elf, console = sys.argv[1], sys.argv[2]
    top = int(sys.argv[3]) if len(sys.argv) > 3 else 20
    table = symbols(elf)
    starts = [t[0] for t in table]
    leaf, kinds = collections.Counter(), collections.Counter()
    n = 0
    with open(console, encoding="ascii", errors="replace") as f:
        for line in f:
            if not line.startswith("PIL-SAMPLE "):
                continue
            _, pc = line.split()
            name = lookup(table, starts, int(pc, 16))
            leaf[name] += 1
            n += 1
            short = name.rsplit("::", 1)[-1]
            if short in SOFT_FLOAT:
                kinds[SOFT_FLOAT[short]] += 1
    if n == 0:
        sys.exit(f"{console}: no PIL-SAMPLE lines (build the image with --features profile)")
    soft = sum(kinds.values())
    print(f"{n} samples; software double precision {100 * soft / n:.1f} %:", ", ".join(
        f"{k} {100 * v / n:.1f} %" for k, v in kinds.most_common()))
    print(f"\nby function (top {top}):")
    for name, v in leaf.most_common(top):
        print(f"  {100 * v / n:5.1f} %  {name}")


if __name__ == "__main__":
    main()
