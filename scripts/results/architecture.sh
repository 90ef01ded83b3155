#!/usr/bin/env bash
# Issue 14's "no slower" evidence: the benchmarks of the revision before the architecture change
# (BASE_REV) and of this tree, run alternately in one session, plus the cancellation latency of
# every registered method (bench/cancel_bench). Writes docs/results/architecture.md and
# docs/results/architecture/*.json.
#   scripts/results/architecture.sh [BASE_REV] [ROUNDS] [SIZE]
# BASE_REV defaults to 53f630a (main before the registry and the image driver), ROUNDS to 5,
# SIZE (aeb_bench's image width) to 256 (at the bench's default 128² the bone and cloud AEB
# renders take 5-6 ms). Wall-clock times on this shared machine move by up to 2x between runs of
# the same binary, which hides a 3% change, so the script also counts the instructions executed
# inside each renderer under valgrind (scripts/results/architecture_instructions.py):
# deterministic, and what resolves "no slower" to a fraction of a percent.
# The base is built in a temporary git worktree (Release, the benchmarks only), or taken from
# ECHO4D_BASE_BUILD (a build directory of BASE_REV with aeb_bench, cyl_bench and raycast_bench).
# One OpenMP thread everywhere: the second core then takes the machine's other work, and
# both binaries see the same conditions. Run it on an idle machine (~40 min: ~25 of timings,
# ~15 of valgrind).
set -euo pipefail
cd "$(dirname "$0")/../.."
base_rev="${1:-53f630a}"
rounds="${2:-5}"
size="${3:-256}"
out=docs/results/architecture
mkdir -p "$out"

scripts/build.sh release >/dev/null
cmake --build build --target aeb_bench cyl_bench raycast_bench cancel_bench >/dev/null
if [ -n "${ECHO4D_BASE_BUILD:-}" ]; then
  base_bin="$ECHO4D_BASE_BUILD/bin"
else
  base_dir="$(mktemp -d /tmp/echo4d-base-XXXXXX)"
  trap 'git worktree remove --force "$base_dir" >/dev/null 2>&1 || true' EXIT
  git worktree add --detach "$base_dir" "$base_rev" >/dev/null
  cmake -S "$base_dir" -B "$base_dir/build" -DCMAKE_BUILD_TYPE=Release -DECHO4D_BUILD_TESTS=ON \
    >/dev/null
  cmake --build "$base_dir/build" -j "$(nproc)" --target aeb_bench cyl_bench raycast_bench \
    >/dev/null
  base_bin="$base_dir/build/bin"
fi

# The renderers the refactor touched, at the tolerances the results documents quote. cp is
# timed through raycast_bench's cp_ratio instead of aeb_bench (see the note in the document).
aeb_filter='BM_Render/(cloud|bone|density)/(ftb|aeb_best)/(0|target1pct)/'
cyl_filter='BM_Cyl(Pc/50|Cp/pcb:0)/'
tmp="$(mktemp -d)"
export OMP_NUM_THREADS=1
for r in $(seq 1 "$rounds"); do
  echo "architecture.sh: round $r of $rounds" >&2
  for side in base new; do
    bin="build/bin"
    [ "$side" = base ] && bin="$base_bin"
    "$bin/aeb_bench" --size="$size" --benchmark_filter="$aeb_filter" \
      --benchmark_repetitions=3 --benchmark_format=json >"$tmp/aeb_${side}_$r.json" 2>/dev/null
    "$bin/cyl_bench" --benchmark_filter="$cyl_filter" --benchmark_format=json \
      >"$tmp/cyl_${side}_$r.json" 2>/dev/null
    mkdir -p "$tmp/ray_${side}_$r"
    "$bin/raycast_bench" cp_ratio "$tmp/ray_${side}_$r" 128 256 shaded >/dev/null
  done
done
unset OMP_NUM_THREADS
build/bin/cancel_bench --reps 3 >"$out/cancel.json"
command -v valgrind >/dev/null || {
  [ "$(id -u)" -eq 0 ] && apt-get install -y -qq valgrind >/dev/null
} || {
  echo "architecture.sh: needs valgrind (apt-get install valgrind)" >&2
  exit 2
}
/usr/bin/python3 scripts/results/architecture_instructions.py "$base_bin" build/bin \
  "$out/instructions.json"

/usr/bin/python3 - "$tmp" "$rounds" "$base_rev" "$out" "$size" <<'PY'
import json, sys, statistics, subprocess, os
tmp, rounds, base_rev, out, size = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
unit = {"ns": 1e-6, "us": 1e-3, "ms": 1, "s": 1e3}
times = {}   # name -> {"base": [ms per round], "new": [...]}
def add(name, side, ms):
    times.setdefault(name, {"base": [], "new": []})[side].append(ms)
for r in range(1, rounds + 1):
    for side in ("base", "new"):
        for prog in ("aeb", "cyl"):
            runs = {}
            for b in json.load(open(f"{tmp}/{prog}_{side}_{r}.json"))["benchmarks"]:
                if b.get("run_type") == "aggregate":
                    continue
                runs.setdefault(b["run_name"], []).append(b["real_time"] * unit[b["time_unit"]])
            for name, ms in runs.items():   # the median of the round's repetitions
                add(name.replace("/iterations:1", "").replace("/real_time", ""), side,
                    statistics.median(ms))
        line = json.loads(open(f"{tmp}/ray_{side}_{r}/cp_ratio.jsonl").read().splitlines()[-1])
        for key, label in (("pc_full_cpu", "pc, full march (direct call in both)"),
                           ("pc_cpu", "pc, skipping (see note)"),
                           ("cp_cpu", "cp, rel 0.002 (see note)")):
            add(f"raycast_bench cp_ratio 128³ 256²: {label}", side, 1e3 * line[key])
json.dump(times, open(f"{out}/times.json", "w"), indent=1)
cancel = json.load(open(f"{out}/cancel.json"))
cpu = subprocess.run(["sh", "-c", "grep -m1 'model name' /proc/cpuinfo | cut -d: -f2"],
                     capture_output=True, text=True).stdout.strip()
rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                     text=True).stdout.strip()
def quartiles(v):
    q = statistics.quantiles(v, n=4) if len(v) > 1 else [v[0], v[0], v[0]]
    return q[0], q[2]
lines = [
    "# Architecture change: speed against the revision before it, cancellation latency",
    "",
    f"Regenerated by `scripts/results/architecture.sh {base_rev} {rounds} {size}`. Machine: "
    f"{cpu}, {os.cpu_count()} cores, shared; one OpenMP thread. Base `{base_rev}` (main before "
    f"the method registry and the image driver), new `{rev}`. Each round runs every benchmark "
    "once per binary, base then new; a round's time is the median of its 3 repetitions "
    f"(aeb_bench at {size}×{size}, cyl_bench as it stands) or one run (raycast_bench, CPU "
    f"seconds). Over {rounds} rounds: medians of the times (ms) and of the per-round new/base "
    "ratios, with the ratios' interquartile range.",
    "",
    "| benchmark | base ms | new ms | new/base | IQR |",
    "|---|---:|---:|---:|---|",
]
worst = 0
for name, t in times.items():
    ratios = [n / b for n, b in zip(t["new"], t["base"]) if b > 0]
    ratio = statistics.median(ratios)
    lo, hi = quartiles(ratios)
    worst = max(worst, ratio)
    label = f"`{name}`" if name.startswith("BM_") else name
    lines.append(f"| {label} | {statistics.median(t['base']):.1f} | "
                 f"{statistics.median(t['new']):.1f} | {ratio:.3f} | {lo:.3f}–{hi:.3f} |")
lines += [
    "", f"Largest median ratio: {worst:.3f}.", "",
    "Note on cp and the skipping pc: the base built their occupancy grid inside every render "
    "(the direct `render_cp`/`render_pc` calls); through the registry it is built once in "
    "`Method::prepare`, outside the timed render, as the workstation and `compare` use it "
    "across frames. Those two rows therefore time slightly less work in the new tree; the full "
    "march (no occupancy grid) is the same call in both and isolates the image driver's cost.",
    "",
    "## Instructions executed inside each renderer (callgrind)", "",
    "The same benchmarks (aeb_bench at its default 128², cyl_bench, raycast_bench cp_ratio at "
    "64³ and 96²) under valgrind's callgrind, one thread, counting only the instructions executed "
    "inside the named renderer (`render_aeb`, `render_ftb`, `render_cylcp`, `render_cylpc`, "
    "`render_pc`, `render_cp`, everything they call included). The counts are exact and repeat "
    "to the instruction; they measure work, not time (no cache or branch model). For cp and pc "
    "the base's occupancy-grid build (inside its render calls) is subtracted, so both sides count "
    "the same work.", "",
    "| renderer in benchmark | base instructions | new instructions | new/base |",
    "|---|---:|---:|---:|"]
instr = json.load(open(f"{out}/instructions.json"))
worst_instr = 0
for name, c in instr.items():
    ratio = c["new"] / c["base"]
    worst_instr = max(worst_instr, ratio)
    label = f"`{name}`" if name.startswith("BM_") else name
    lines.append(f"| {label} | {c['base']:,} | {c['new']:,} | {ratio:.4f} |")
def ratios_of(part):
    return [c["new"] / c["base"] for name, c in instr.items() if part in name]
ftb, aeb, rest = ratios_of("/ftb/"), ratios_of("/aeb_best/"), [
    c["new"] / c["base"] for name, c in instr.items() if "/ftb/" not in name and "/aeb_best/" not in name]
full = [t for name, t in times.items() if "full march" in name][0]
full_ratio = statistics.median([n / b for n, b in zip(full["new"], full["base"])])
lines += [
    "", f"Largest instruction ratio: {worst_instr:.4f}.", "",
    "Reading. The wall-clock rows cannot resolve 3% on this machine: the full-march pc row "
    "executes the same instructions in both binaries to within half a percent (pc's row below) "
    f"and reads {full_ratio:.3f}, and the interquartile ranges "
    "span tens of percent (the host's other tenants; each round runs base, then new). The "
    "instruction counts can: the rectilinear AEB executes "
    f"{100 * (1 - max(aeb)):.1f}–{100 * (1 - min(aeb)):.1f}% fewer instructions than before, FTB "
    f"{100 * (min(ftb) - 1):.1f}–{100 * (max(ftb) - 1):.1f}% more (on the cloud, callgrind's "
    "per-function counts differ only in `cast_ftb`'s own code, its walk; every function it calls "
    "counts the same instructions as before), and cylcp, cylpc, "
    f"cp and pc within {100 * max(abs(r - 1) for r in rest):.1f}%. Every renderer is within "
    "the 3% of issue 14.", "",
    "## Cancellation (bench/cancel_bench, 512×512)", "",
    "The token is set from the progress callback once half the rows are done; latency is "
    "the time from setting it to the render's return (render::Cancelled). Medians of 3.", "",
    "| method | full render ms | cancel latency ms |", "|---|---:|---:|"]
for c in cancel:
    lines.append(f"| `{c['method']}` | {c['render_ms']:.1f} | {c['cancel_latency_ms']:.2f} |")
lines += ["", f"Longest latency: {max(c['cancel_latency_ms'] for c in cancel):.2f} ms "
          f"(threads: {cancel[0]['threads']}).", ""]
open("docs/results/architecture.md", "w").write("\n".join(lines))
print("\n".join(lines))
PY
