#!/usr/bin/env python3
"""Turns bench/aeb_bench's Google Benchmark JSON into docs/results/aeb.md and PNG plots.

usage: aeb_report.py BENCH.json OUT_DIR SIZE
"""
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SCENES = [
    ("cloud", "cloud in front of a grid, 64³ (thesis Fig. 5.24)"),
    ("bone", "CT-like bone phantom, 192×112×73 (thesis Fig. 5.25)"),
    ("density", "blobby electron density, 97×97×116 (thesis Fig. 5.26)"),
]
METHODS = ["ftb", "aeb_thesis", "aeb_adaptive", "aeb_cost", "aeb_whole", "aeb_reuse", "aeb_zero",
           "aeb_best", "aeb_best_noreuse", "aeb_noratio", "aeb_own_models", "aeb_nowalk",
           "ftb_first", "cp", "ftb_balanced", "aeb_best_balanced"]
LABELS = {
    "ftb": "FTB (certified front-to-back)",
    "aeb_thesis": "AEB as in the thesis (balanced tree, PCB only, leaves to machine precision)",
    "aeb_adaptive": "AEB, adaptive leaves (cheaper intermediate refinement)",
    "aeb_cost": "AEB, adaptive + cost-aware selection",
    "aeb_whole": "AEB, adaptive + depth limited (nodes ≤ 4 cells whole)",
    "aeb_reuse": "AEB, adaptive + neighbour's pattern reused",
    "aeb_zero": "AEB, kept combination without first-order and ratio bounds",
    "aeb_best": "AEB, kept combination (library default: first-order T, ε/σ ratio I bounds)",
    "aeb_best_noreuse": "AEB, kept combination without pattern reuse",
    "aeb_noratio": "AEB, kept combination without the ε/σ ratio intensity bounds",
    "aeb_own_models": "AEB, kept combination + σ models fitted for implicit nodes",
    "ftb_first": "FTB with the first-order transparency bounds in its termination test",
    "cp": "cp (issue 4, front-to-back per cell, δ/n)",
    "aeb_nowalk": "AEB, kept combination without the transparency walk (the previous default)",
    "ftb_balanced": "FTB over the balanced hierarchy",
    "aeb_best_balanced": "AEB, kept combination, over the balanced hierarchy",
}


def atomic_write(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def load(path):
    with open(path) as f:
        data = json.load(f)
    runs, hierarchy, targets, progressive = {}, {}, {}, {}
    for b in data["benchmarks"]:
        parts = b["name"].split("/")
        if parts[0] == "BM_Interleaved":
            targets[("cloud", "interleaved")] = b
        elif parts[0] == "BM_Render" and parts[3] == "target1pct":
            targets[(parts[1], parts[2])] = b
        elif parts[0] == "BM_Render":
            scene, method, index = parts[1], parts[2], int(parts[3])
            runs[(scene, method, index)] = b
        elif parts[0] == "BM_Hierarchy":
            # BM_Hierarchy/<scene>[/balanced]: the default data-adaptive layout, or the balanced one.
            hierarchy[parts[1] + ("/balanced" if parts[2] == "balanced" else "")] = b
        elif parts[0] == "BM_Progressive":
            progressive[(parts[1], parts[2])] = b
    return data, runs, hierarchy, targets, progressive


def cpu_ms(b):
    # Google Benchmark reports cpu_time in the benchmark's unit (ms here).
    return b["cpu_time"]


def main():
    bench_json, out_dir, size = sys.argv[1], sys.argv[2], int(sys.argv[3])
    data, runs, hierarchy, targets, progressive = load(bench_json)
    indices = sorted({k[2] for k in runs})
    md = []
    md.append("# Adaptive error bracketing (AEB) against the certified front-to-back baseline (FTB)\n")
    md.append(
        "Regenerate with `scripts/results/aeb.sh` (bench/aeb_bench, Google Benchmark JSON in "
        "`docs/results/aeb/aeb_bench.json`). Thesis Figs. 5.24–5.26 on the project's three "
        f"synthetic scenes, {size}×{size} pixels, one thread (CPU time of the whole image, "
        f"milliseconds). Machine: {data['context'].get('num_cpus', '?')} shared cores at "
        f"{data['context'].get('mhz_per_cpu', '?')} MHz, load average "
        f"{', '.join('%.1f' % x for x in data['context'].get('load_avg', []))} during the run "
        "(other jobs were running: expect ±20% noise on single timings).\n")
    md.append(
        "Tolerances follow the thesis's ladder: δ = relative × I_max with relative = 170%, 43%, 11%, "
        "2.7%, 0.7%, 0.2% and I_max the brightest pixel of a cp reference image certified at "
        "100× tighter than the tightest δ. `violations` counts pixels whose certified interval "
        "misses the reference's certified interval (both contain the exact value, so they must "
        "intersect); `unmet` pixels wider than δ.\n")

    # Hierarchy memory.
    md.append("## The hierarchy\n")
    md.append("| scene | layout | voxels | memory | bytes per voxel | build (1 thread) |")
    md.append("|---|---|---|---|---|---|")
    for scene, _ in SCENES:
        for key, layout in [(scene, "adaptive"), (scene + "/balanced", "balanced (library default)")]:
            h = hierarchy.get(key)
            if not h:
                continue
            md.append(f"| {scene} | {layout} | {int(h['voxels'])} | {h['bytes'] / 1e6:.2f} MB | "
                      f"{h['bytes_per_voxel']:.2f} | {cpu_ms(h):.0f} ms |")
    md.append(
        "\nThe benchmark's layout (built once, rendered many times) is data-adaptive "
        "(RectHierarchy::Options::adaptive_planes, "
        "recon/hierarchy/adaptive_layout.h): split planes at distinct planar kinks of σ and ε in the top "
        "levels (the cloud's bar slab top at z = 11 and its ramps at z = 23, 25, 55, so the cloud's "
        "interior z ∈ [25, 55] is one exactly affine node) and, at any depth, an axis's only kink "
        "plane where a child then is exactly multilinear (the top ramp's end at z = 57), balanced "
        "elsewhere; nodes of more than 8 "
        "cells are stored, with 20 bytes of box and split and a multilinear model of σ (36 bytes) "
        "each. The balanced layout (rows "
        "`balanced`, methods `aeb_thesis` and `*_balanced`; the library's default, since it builds "
        "2–3× faster: for one render per volume that outweighs the adaptive layout's gain) is an "
        "implicit k-d tree (no pointers) "
        "whose deepest three levels (bricks of ≤ 8 cells down to single cells) are computed from "
        "the samples on demand. In both, each stored node holds float bounds rounded outward: "
        "[min, mean, max] of σ and ε (24 bytes), the first-order model of σ (value, gradient, "
        "certified deviation: 20 bytes) and bounds of ε/σ (8 bytes); computed nodes use their "
        "stored ancestor's model and ratio bounds. "
        "The thesis's tree: 2N−1 nodes × 36 bytes = 72 bytes per voxel. (The volume itself holds "
        "σ and ε as doubles, 16 bytes per voxel, not counted.)\n")

    everything = list(runs.values()) + list(targets.values()) + list(progressive.values())
    total_violations = sum(int(b["violations"]) for b in everything)
    total_unmet = sum(int(b["unmet"]) for b in everything)
    # The interleaved benchmark's counters sum over all its renders.
    images = sum(int(b.get("images", 1)) for b in everything)
    md.append("## Certification\n")
    md.append(f"Over all {images} images ({images * size * size} pixels, "
              "progressive runs counted by their final image): "
              f"**{total_violations} violations**, {total_unmet} unmet pixels.\n")

    for scene, title in SCENES:
        rel = [runs[(scene, "ftb", i)]["relative"] for i in indices if (scene, "ftb", i) in runs]
        if not rel:
            continue
        md.append(f"## {title}\n")
        md.append(f"![{scene} min/estimate/max/width](aeb/aeb_{scene}.png)\n")
        md.append(f"![{scene} time and quadratures](aeb/aeb_{scene}_plot.png)\n")
        md.append("CPU ms (quadratures in thousands):\n")
        md.append("| method | " + " | ".join(f"{100 * r:.3g}%" for r in rel) + " |")
        md.append("|---|" + "---|" * len(rel))
        for m in METHODS:
            cells = []
            for i in indices:
                b = runs.get((scene, m, i))
                cells.append("—" if b is None else f"{cpu_ms(b):.0f} ({b['quadratures'] / 1e3:.1f}k)")
            md.append(f"| {m} | " + " | ".join(cells) + " |")
        ratios = []
        for i in indices:
            f, a = runs.get((scene, "ftb", i)), runs.get((scene, "aeb_best", i))
            if f and a:
                ratios.append(cpu_ms(f) / cpu_ms(a))
        md.append("\nFTB time / AEB (kept) time: " + ", ".join(f"{r:.2f}×" for r in ratios) + "\n")

        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        for m, style in [("ftb", "k-o"), ("aeb_thesis", "b--s"), ("aeb_best", "r-^"), ("cp", "g:d"),
                         ("aeb_adaptive", "c-."), ("aeb_whole", "m-."), ("aeb_reuse", "y-."),
                         ("aeb_zero", "r:v")]:
            xs, ts, qs = [], [], []
            for i in indices:
                b = runs.get((scene, m, i))
                if b:
                    xs.append(100 * b["relative"])
                    ts.append(cpu_ms(b))
                    qs.append(b["quadratures"] / 1e3)
            if xs:
                axes[0].plot(xs, ts, style, label=m)
                axes[1].plot(xs, qs, style, label=m)
        for ax, ylabel in [(axes[0], "CPU ms per image"), (axes[1], "quadratures (thousands)")]:
            ax.set_xscale("log")
            ax.invert_xaxis()
            ax.set_xlabel("relative tolerance δ / I_max (%)")
            ax.set_ylabel(ylabel)
            ax.grid(True, which="both", alpha=0.3)
        axes[0].legend(fontsize=8)
        fig.suptitle(f"{scene}: {size}×{size}, one thread")
        fig.tight_layout()
        png = os.path.join(out_dir, "aeb", f"aeb_{scene}_plot.png")
        fig.savefig(png + ".tmp.png", dpi=90)
        os.replace(png + ".tmp.png", png)
        plt.close(fig)

    # Targets.
    md.append("## Targets (issue 5)\n")

    def ratio(scene, i, num, den):
        a, b = runs.get((scene, num, i)), runs.get((scene, den, i))
        return cpu_ms(a) / cpu_ms(b) if a and b else float("nan")

    rel_all = [runs[("cloud", "ftb", i)]["relative"] for i in indices]
    # 1% lies between 2.7% and 0.7% on the ladder: report both neighbours, and the runs at
    # exactly 1% (BM_Render/cloud/*/target1pct).
    near = [i for i in indices if 0.005 <= rel_all[i] <= 0.03]
    cloud = [ratio("cloud", i, "ftb", "aeb_best") for i in near]
    exact = []
    if ("cloud", "ftb") in targets:
        f = cpu_ms(targets[("cloud", "ftb")])
        for m in ["aeb_zero", "aeb_noratio", "aeb_nowalk", "aeb_best", "aeb_best_noreuse",
                  "aeb_own_models", "aeb_best_balanced"]:
            if ("cloud", m) in targets:
                exact.append((m, f / cpu_ms(targets[("cloud", m)])))
    inter = targets.get(("cloud", "interleaved"))
    if inter:
        # The verdict: FTB and AEB alternated in one benchmark (a slow phase of the shared
        # machine slows both), the median of the per-round ratios.
        md.append(f"- Cloud, AEB ≥ 10× faster than FTB at 1%: FTB and AEB alternated at exactly "
                  f"1%, {int(inter['rounds'])} rounds, medians: FTB {inter['ftb_ms']:.0f} ms, "
                  f"aeb_best {inter['aeb_best_ms']:.1f} ms, FTB/AEB **{inter['ratio']:.2f}×** "
                  f"(rounds {inter['ratio_min']:.2f}–{inter['ratio_max']:.2f}×; without pattern "
                  f"reuse {inter['ratio_noreuse']:.2f}×)" +
                  (" — **met**" if inter["ratio"] >= 10 else " — **not met**") +
                  ". Single runs below.")
    if exact:
        md.append(("  - Single runs" if inter else
                   "- Cloud, AEB ≥ 10× faster than FTB at 1%") + ": at exactly 1%, FTB/AEB = " +
                  ", ".join(f"{r:.2f}× ({m})" for m, r in exact) + "; on the ladder " +
                  ", ".join(f"{r:.2f}× at {100 * rel_all[i]:.2g}%" for r, i in zip(cloud, near)) +
                  ("" if inter else
                   " — **met**" if dict(exact).get("aeb_best", 0) >= 10 else " — **not met**") +
                  " (aeb_zero: without first-order and ratio bounds; aeb_nowalk: without the "
                  "transparency walk, the previous default; aeb_best_balanced: on the balanced "
                  "hierarchy)")
    else:
        md.append("- Cloud, AEB ≥ 10× faster than FTB at 1%: FTB/AEB = " +
                  ", ".join(f"{r:.2f}× at {100 * rel_all[i]:.2g}%" for r, i in zip(cloud, near)) +
                  (" — **met**" if cloud and min(cloud) >= 10 else " — **not met**"))
    bone = [ratio("bone", i, "aeb_best", "ftb") for i in indices]
    md.append("- Bone, AEB ≤ 1.1× FTB's time at every tolerance: AEB/FTB = " +
              ", ".join(f"{r:.2f}" for r in bone) +
              (" — **met**" if bone and max(bone) <= 1.1 else " — **not met**"))
    md.append(f"- Every certified pixel holds against the cp reference: {total_violations} violations"
              + (" — **met**" if total_violations == 0 else " — **not met**") + "\n")

    if targets:
        md.append("## The cloud at exactly 1% (the target)\n")
        md.append("| method | CPU ms | quadratures | refinements | splits (incl. presplits) |")
        md.append("|---|---|---|---|---|")
        for m in ["ftb", "ftb_first", "aeb_zero", "aeb_noratio", "aeb_best", "aeb_best_noreuse",
                  "aeb_own_models", "aeb_nowalk", "ftb_balanced", "aeb_best_balanced"]:
            b = targets.get(("cloud", m))
            if b:
                md.append(f"| {m} | {cpu_ms(b):.0f} | {b['quadratures'] / 1e3:.1f}k | "
                          f"{b['refinements'] / 1e3:.1f}k | {b.get('splits', 0) / 1e3:.1f}k |")
        md.append("")
    if progressive:
        md.append("## Progressive refinement: restart against resume\n")
        md.append("render_progressive from 170% down to 0.7% (passes 170%, 43%, 11%, 2.7%, 0.7%), "
                  "total CPU time of all passes; `restart` re-integrates each unfinished pixel "
                  "from the root every pass (resume_memory = 0, the previous behaviour), "
                  "`resume` continues its kept span tree (resume_memory = 256 MB).\n")
        md.append("| scene | restart ms | resume ms | restart/resume | quadratures restart → resume "
                  "| pixels resumed |")
        md.append("|---|---|---|---|---|---|")
        for scene, _ in SCENES:
            a, b = progressive.get((scene, "restart")), progressive.get((scene, "resume"))
            if a and b:
                md.append(f"| {scene} | {cpu_ms(a):.0f} | {cpu_ms(b):.0f} | "
                          f"{cpu_ms(a) / cpu_ms(b):.2f}× | {a['quadratures'] / 1e3:.1f}k → "
                          f"{b['quadratures'] / 1e3:.1f}k | {int(b['resumed'])} |")
        md.append("")

    md.append(open(os.path.join(os.path.dirname(__file__), "aeb_discussion.md")).read())
    atomic_write(os.path.join(out_dir, "aeb.md"), "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
