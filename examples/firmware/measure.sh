#!/usr/bin/env bash
# Code size and stack use of the example firmware (README.md): builds it with nightly's
# `-Z emit-stack-sizes`, prints the section sizes, the largest stack frames and, with python3,
# the deepest call chain of one update and of the whole program.
#
#   bash examples/firmware/measure.sh           # report
#   bash examples/firmware/measure.sh --check   # and fail when over the enforced budgets:
#                                               # flash 256 KiB, RAM 128 KiB (state + one update)
set -euo pipefail
check=${1:-}
cd "$(dirname "${BASH_SOURCE[0]}")"
target=thumbv7em-none-eabihf
rustup target add --toolchain nightly "$target" >/dev/null 2>&1
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$HOME/.cache/ipercept-target}-firmware-stack
RUSTFLAGS="-C link-arg=-Tlink.x -Z emit-stack-sizes" cargo +nightly build --release --quiet
elf="$CARGO_TARGET_DIR/$target/release/ipercept-firmware"
llvm-size -A "$elf" | grep -E '^(section|\.vector_table|\.text|\.rodata|\.data|\.bss) '
status=0
if [[ $check == --check ]]; then
    flash=$(llvm-size -A "$elf" | awk '$1 ~ /^\.(vector_table|text|rodata|data)$/ { s += $2 } END { print s }')
    ram=$(llvm-size -A "$elf" | awk '$1 ~ /^\.(data|bss)$/ { s += $2 } END { print s + 0 }')
    echo "flash $flash bytes (budget 262144), static RAM $ram bytes (budget 0)"
    if ((flash > 262144 || ram > 0)); then status=1; fi
fi
echo "largest stack frames (bytes):"
llvm-readobj --stack-sizes "$elf" | grep -E '^\s+(Functions|Size):' | paste - - |
    awk '{gsub(/[][]/, "", $2); print $4, $2}' |
    while read -r size name; do echo "$((size)) $name"; done | sort -rn | sed -n 1,8p
if command -v python3 >/dev/null; then
    # `sed -n 1p`, not `head -n 1`: head would exit early, and a later write into the closed pipe
    # would kill grep and, under pipefail, this script.
    update=$(llvm-nm "$elf" | grep -oE '_RN[^ ]*Firmware6update' | sed -n 1p)
    if [[ $check == --check ]]; then
        # The whole program (reset's frame holds the state) within the part's 128 KiB of RAM.
        python3 stack_depth.py "$elf" "$update" reset=131072 || status=1
    else
        python3 stack_depth.py "$elf" "$update" reset
    fi
elif [[ $check == --check ]]; then
    echo "python3 is needed for the stack check"
    status=1
fi
exit $status
