"""Worst-case stack depth of the firmware's call graph.

Reads the per-function frame sizes (`llvm-readobj --stack-sizes`, from `-Z emit-stack-sizes`)
and the direct calls (`bl`/`b.w`/`b` to a symbol in `llvm-objdump -d`), and prints the deepest
chain from ROOT: the sum of the frames on it. Valid as a bound when there is no recursion and no
indirect call (both are reported if found).

    python3 stack_depth.py ELF ROOT[=BUDGET] [ROOT[=BUDGET] ...]

With `ROOT=BUDGET` (bytes), the exit status is 1 when the chain from ROOT is deeper than BUDGET
or when recursion or an indirect call makes the sum no bound.
"""

import re
import subprocess
import sys


def main() -> int:
    elf = sys.argv[1]
    roots, budgets = [], {}
    for arg in sys.argv[2:]:
        root, _, budget = arg.partition("=")
        roots.append(root)
        if budget:
            budgets[root] = int(budget)
    sizes_text = subprocess.run(
        ["llvm-readobj", "--stack-sizes", elf], capture_output=True, text=True, check=True
    ).stdout
    sizes = {}
    for name, size in re.findall(r"Functions: \[([^\]]+)\]\s+Size: (0x[0-9A-Fa-f]+)", sizes_text):
        for n in name.split(", "):
            sizes[n] = int(size, 16)
    dis = subprocess.run(
        ["llvm-objdump", "-d", "--no-show-raw-insn", elf], capture_output=True, text=True, check=True
    ).stdout
    calls, current, indirect = {}, None, set()
    for line in dis.splitlines():
        m = re.match(r"^[0-9a-f]+ <(.+)>:$", line)
        # `$t`/`$d` are ARM mapping symbols (Thumb code / data), not functions.
        if m and not m.group(1).startswith("$"):
            current = m.group(1)
            calls.setdefault(current, set())
            continue
        if current is None:
            continue
        m = re.search(r"\s(bl|blx|b|b\.w)\s+0x[0-9a-f]+ <([^+>]+)(\+0x[0-9a-f]+)?>", line)
        if m and m.group(2) != current and not m.group(2).startswith("$"):
            calls[current].add(m.group(2))
        elif re.search(r"\sblx\s+r\d+", line):
            indirect.add(current)
    recursive = set()

    def depth(f, stack):
        if f in stack:
            recursive.add(f)
            return 0, []
        best, path = 0, []
        for g in calls.get(f, ()):
            d, p = depth(g, stack | {f})
            if d > best:
                best, path = d, p
        return sizes.get(f, 0) + best, [f] + path

    status = 0
    for root in roots:
        if root not in calls:
            print(f"{root}: no such function in {elf}")
            status = 1
            continue
        total, path = depth(root, frozenset())
        budget = budgets.get(root)
        verdict = "" if budget is None else f" (budget {budget}: {'ok' if total <= budget else 'OVER'})"
        print(f"{root}: worst chain {total} bytes{verdict}")
        for f in path:
            print(f"  {sizes.get(f, 0):6d}  {f}")
        if budget is not None and total > budget:
            status = 1
    if recursive:
        print("recursion through:", ", ".join(sorted(recursive)))
    if indirect:
        print("indirect calls in:", ", ".join(sorted(indirect)))
    if budgets and (recursive or indirect):
        print("no stack bound: recursion or indirect calls")
        status = 1
    return status


if __name__ == "__main__":
    sys.exit(main())
