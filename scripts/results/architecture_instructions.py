#!/usr/bin/python3
"""Instructions executed inside each image renderer, base revision against this tree.

Wall-clock medians on this shared 2-core machine move by up to 2x between runs of the same
binary (docs/results/architecture.md shows the spread), so a 3% change cannot be resolved by
timing alone. Valgrind's callgrind counts the instructions executed inside one function
(--toggle-collect), deterministically: the same binary and input give the same count to the
last instruction. The counts measure work added or removed by a change, not time (caches and
branch prediction are not modelled): they complement the timings, they do not replace them.

  architecture_instructions.py BASE_BIN NEW_BIN OUT_JSON
Runs every case below under callgrind (two at a time, one OpenMP thread each) and writes
{case: {"base": Ir, "new": Ir}} to OUT_JSON.
"""
import json, os, re, subprocess, sys, tempfile
from concurrent.futures import ThreadPoolExecutor

base_bin, new_bin, out_json = sys.argv[1], sys.argv[2], sys.argv[3]

# (case name, program, arguments, function whose inclusive cost is counted, function whose
# inclusive cost is subtracted or None). The occupancy grid is subtracted from cp and pc: the
# base built it inside every render_cp/render_pc call, the registry builds it once in prepare.
AEB = "BM_Render/{}/{}/{}/"
cases = []
for scene in ("cloud", "bone", "density"):
    for method, fn in (("ftb", "render_ftb"), ("aeb_best", "render_aeb")):
        cases.append((AEB.format(scene, method, 0), "aeb_bench",
                      ["--benchmark_filter=" + AEB.format(scene, method, 0)], fn, None))
for method, fn in (("ftb", "render_ftb"), ("aeb_best", "render_aeb")):
    name = AEB.format("cloud", method, "target1pct")
    cases.append((name, "aeb_bench", ["--benchmark_filter=" + name], fn, None))
cases.append(("BM_CylCp/pcb:0/", "cyl_bench",
              ["--benchmark_filter=BM_CylCp/pcb:0/", "--benchmark_repetitions=1"],
              "render_cylcp", None))
cases.append(("BM_CylPc/50/", "cyl_bench",
              ["--benchmark_filter=BM_CylPc/50/", "--benchmark_repetitions=1"],
              "render_cylpc", None))
for label, fn in (("pc (skipping and full march)", "render_pc"), ("cp, rel 0.002", "render_cp")):
    cases.append((f"raycast_bench cp_ratio 64³ 96²: {label}", "raycast_bench",
                  ["cp_ratio", "{tmp}", "64", "96", "shaded"], fn,
                  "echo4d::recon::RectOccupancy::RectOccupancy("))


def count(side, case):
    name, program, args, fn, subtract = case
    binary = os.path.join(base_bin if side == "base" else new_bin, program)
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "callgrind.out")
        cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=" + out,
               f"--toggle-collect=echo4d::recon::{fn}(*", binary] + [
                   a.replace("{tmp}", tmp) for a in args]
        subprocess.run(cmd, check=True, capture_output=True,
                       env=dict(os.environ, OMP_NUM_THREADS="1"))
        report = subprocess.run(["callgrind_annotate", "--inclusive=yes", out],
                                check=True, capture_output=True, text=True).stdout
    total = None
    subtracted = 0
    for line in report.splitlines():
        m = re.match(r"\s*([\d,]+) .*PROGRAM TOTALS", line)
        if m:
            total = int(m.group(1).replace(",", ""))
        # The constructor's inclusive line (not its OpenMP outlined body, counted inside it).
        if subtract and subtract in line and "_omp_fn" not in line:
            subtracted = int(line.split()[0].replace(",", ""))
    print(f"{side:4} {name}: {total} - {subtracted}", file=sys.stderr, flush=True)
    return total - subtracted


jobs = [(side, case) for case in cases for side in ("base", "new")]
with ThreadPoolExecutor(max_workers=2) as pool:
    counts = list(pool.map(lambda job: count(*job), jobs))
result = {}
for (side, case), n in zip(jobs, counts):
    result.setdefault(case[0], {})[side] = n
json.dump(result, open(out_json, "w"), indent=1)
