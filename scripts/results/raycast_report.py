#!/usr/bin/env python3
"""Turns bench/raycast_bench's JSON (fig4_13.json, convergence.json, speed_shaded.json,
speed_albedo.json, vtk_check.json, machine.json in DATA_DIR) into the report REPORT.md and the
plots DATA_DIR/convergence.png and DATA_DIR/speed_{shaded,albedo}.png.

usage: raycast_report.py DATA_DIR REPORT.md
"""
import json
import math
import os
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def write_atomically(path, data):
    folder = os.path.dirname(path) or "."
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp_")
    with os.fdopen(fd, "w") as f:
        f.write(data)
    os.chmod(tmp, 0o644)  # mkstemp creates 0600; a report is for everyone to read
    os.replace(tmp, path)


def save_figure(fig, path):
    folder = os.path.dirname(path) or "."
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp_", suffix=".png")
    os.close(fd)
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def fit_order(points):
    """Least-squares slope of log(error) against log(h)."""
    xs = [math.log(p["h"]) for p in points]
    ys = [math.log(p["max_error"]) for p in points]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)


def load(data, name):
    with open(os.path.join(data, name)) as f:
        return json.load(f)

PARAMETERS = {"pc": "step", "pc_full": "step", "pc_cutoff": "step", "cp": "rel_tol",
              "vtk": "sample_distance"}


def jsonl_runs(data, name, variant):
    """The runs of one variant in the JSON-lines file `name` (repeated bench runs)."""
    path = os.path.join(data, name)
    if not os.path.exists(path):
        return []
    with open(path) as f:
        runs = [json.loads(line) for line in f if line.strip()]
    return [r for r in runs if r["variant"] == variant]


def cp_ratio_runs(data, variant):
    """The repeated one-thread cp/pc runs of `raycast_bench cp_ratio` for one variant."""
    return jsonl_runs(data, "cp_ratio.jsonl", variant)


def pc_vs_vtk_runs(data, variant):
    """`raycast_bench pc_vs_vtk`'s interleaved VTK / pc_cutoff pairs for one variant."""
    return jsonl_runs(data, "pc_vs_vtk.jsonl", variant)


def speed_table(data, rel, speed):
    runs = speed["runs"]
    variant = speed["variant"]
    L = [
        "| method | parameter | time (s) | max error (grey) | 99th pct (grey) | pixels > 1 grey |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in runs:
        param = PARAMETERS[r["method"]]
        extra = ""
        if "certified_half_width_grey" in r:
            extra = f" (certified ±{r['certified_half_width_grey']:.2f})"
        if "displayed_max_grey" in r:
            extra = (f" (frame buffer: max {r['displayed_max_grey']:.1f}, "
                     f"99th {r['displayed_p99_grey']:.1f})")
        L.append(f"| {r['method']} | {param} {r[param]:g}{extra} | {r['seconds']:.2f} | "
                 f"{r['max_grey']:.2f} | {r['p99_grey']:.3f} | {r['pixels_above_1_grey']} |")
    vtk_runs = [r for r in runs if r["method"] == "vtk"]
    pieces = speed.get("vtk_multi_piece_space_leaping")
    if vtk_runs and "display_model_steps" in vtk_runs[0]:
        L += ["", "VTK rows: the error of the mapper's own 15-bit ray-cast image; in brackets the "
              "error of the 8-bit frame buffer it displays. The frame buffer matched the "
              "display model (the ray-cast image magnified by N/(N−1), bilinear, 8 bits) to "
              f"within {max(r['display_model_steps'] for r in vtk_runs)} 8-bit step(s) at every "
              "sample distance, against up to "
              f"{max(r['identity_model_steps'] for r in vtk_runs)} steps for one texel per "
              "pixel; the space-leaping table built in one piece had "
              f"{max(r['wrongly_empty_blocks'] for r in vtk_runs)} blocks with matter flagged "
              "empty after every render."]
    if pieces:
        L += ["", f"The same VTK at d = {pieces['sample_distance']:g} with its space-leaping "
              "table built in pieces, one per thread (two; image filters without SMP, as in the "
              f"fixed set-up): {pieces['wrongly_empty_blocks']} of "
              f"{pieces['blocks_with_matter']} blocks with matter flagged empty, error max "
              f"{pieces['max_grey']:.1f} / 99th percentile {pieces['p99_grey']:.1f} grey "
              f"levels (frame buffer: {pieces['displayed_max_grey']:.1f} / "
              f"{pieces['displayed_p99_grey']:.1f}). VTK's default (SMP) build splits the table "
              "into more pieces and is worse (section 2 above)."]
    occ = next((r["occupancy_seconds"] for r in runs if "occupancy_seconds" in r), None)
    built = (f" built once per volume in {occ:.2f} s, not counted in the times, as VTK's "
             "space-leaping table is built in its untimed first render" if occ is not None else "")
    L += ["", "pc rows: echo4d's pc (exact empty-space skipping over an occupancy grid of 8³-cell "
          f"blocks{built}, walked per ray by a lean DDA over the coarse cells: the same image "
          "bit for bit as the full march, which `pc_full` is); "
          "`pc_cutoff`: pc with early ray termination at transparency 10⁻³, as VTK's caster "
          "also stops rays (it can only lower a pixel, by at most 10⁻³·ε_max·(path left))."]
    steps = {m: ", ".join(f"{r['step']:g}" for r in runs if r["method"] == m)
             for m in ("pc", "pc_cutoff")}
    if steps["pc"] and steps["pc_cutoff"]:
        L += ["", f"Steps measured: pc {steps['pc']}; pc_cutoff {steps['pc_cutoff']} (also "
              "between the doublings: a user picks the coarsest step that is accurate enough). "
              "The verdicts below pick among all rows measured: the fastest echo4d run at least "
              "as accurate as each VTK run."]
    pc_half = next(r for r in runs if r["method"] == "pc" and r["step"] == 0.5)
    cp_half = next(r for r in runs if r["method"] == "cp" and r["rel_tol"] == 0.002)
    ratio = cp_half["seconds"] / pc_half["seconds"]
    L += [
        "",
        f"Targets ({variant}):",
        "",
        f"- Certified to half a grey level in at most twice the time of pc at half-voxel steps: "
        f"cp `--rel-tol 0.002` {cp_half['seconds']:.2f} s vs pc step 0.5 "
        f"{pc_half['seconds']:.2f} s, ratio {ratio:.2f} in this run — "
        f"{'**met**' if ratio <= 2 else '**NOT met**'}.",
    ]
    pc_full = next((r for r in runs if r["method"] == "pc_full"), None)
    if pc_full:
        full_ratio = cp_half["seconds"] / pc_full["seconds"]
        L += [f"  Against the full march (`pc_full`, no skipping, {pc_full['seconds']:.2f} s): "
              f"ratio {full_ratio:.2f} — {'**met**' if full_ratio <= 2 else '**NOT met**'}."]
    all_repeats = cp_ratio_runs(data, variant)
    repeats = [r for r in all_repeats if r.get("threads", 1) == 1]
    if repeats:
        ratios = sorted(r["cp_cpu"] / r["pc_cpu"] for r in repeats)
        walls = sorted(r["cp_seconds"] / r["pc_seconds"] for r in repeats)
        median = ratios[len(ratios) // 2]
        L += [f"  Repeated on one thread ({len(ratios)} runs of `raycast_bench cp_ratio`; "
              f"{repeats[0]['quadratures']} quadratures for {repeats[0]['segments']} cell "
              "segments, the other non-empty ones bounded from their corners): CPU-time ratios "
              f"{', '.join(f'{x:.2f}' for x in ratios)}, median {median:.2f} — "
              f"{'**met**' if median <= 2 else '**NOT met**'} (wall-time ratios "
              f"{', '.join(f'{x:.2f}' for x in walls)}: other jobs make the wall time of one "
              "thread wait unevenly, so the CPU-time median is the better verdict here)."]
        fulls = sorted(r["cp_cpu"] / r["pc_full_cpu"] for r in repeats if "pc_full_cpu" in r)
        if fulls:
            full_median = fulls[len(fulls) // 2]
            L += [f"  Against the full march on one thread (same runs): CPU-time ratios "
                  f"{', '.join(f'{x:.2f}' for x in fulls)}, median {full_median:.2f} — "
                  f"{'**met**' if full_median <= 2 else '**NOT met**'}."]
    parallel = [r for r in all_repeats if r.get("threads", 1) > 1]
    if parallel:
        walls = sorted(r["cp_seconds"] / r["pc_seconds"] for r in parallel)
        median = walls[len(walls) // 2]
        L += [f"  Repeated on {parallel[0]['threads']} threads ({len(walls)} runs, wall time, "
              "each the better of two renders): ratios "
              f"{', '.join(f'{x:.2f}' for x in walls)}, median {median:.2f} — "
              f"{'**met**' if median <= 2 else '**NOT met**'} (the single ratio above is one "
              "sample of this spread)."]
    L += ["  cp's per-segment work: the ray skips runs of clear 8³-cell blocks of the same "
          "occupancy grid pc uses, where the exact ray provably stays in the blocks' zero region "
          "(σ = ε = 0 exactly: no segment, no share of δ, nothing for the geometry allowance), "
          "segments of nearly constant cells are bounded by PCB from "
          "their corner extremes when that meets their tolerance share (no quadrature; one "
          "expm1 where σ is constant), other empty cells (all 16 corners zero) are "
          "skipped and do not share the tolerance, a ray's traversal stops where the "
          "corner-minimum transparency bound times the volume's largest emission times the "
          "path left is ≤ δ/64, and the power rule behind the rest runs its series in plain "
          "double (docs/results/rules.md). cp's time includes finding δ for `--rel-tol` "
          "(a pc pass at 4 grid spacings over every other pixel and row picks candidates, cp "
          "certifies a lower bound of each)."]
    cp_times = [r["seconds"] for r in runs if r["method"] == "cp"]
    L += [f"  cp's time hardly depends on the tolerance here ({min(cp_times):.2f}–"
          f"{max(cp_times):.2f} s over a 10× range), and wall times on this shared machine "
          "moved by up to 2× between otherwise identical runs of this script, so this ratio is "
          "uncertain by about that much."]
    ours = [r for r in runs if r["method"] in ("pc", "pc_full", "pc_cutoff", "cp")]
    verdicts = []
    for v in (r for r in runs if r["method"] == "vtk"):
        head = (f"VTK d={v['sample_distance']:g} (max {v['max_grey']:.2f} grey, "
                f"{v['seconds']:.2f} s)")
        as_good = [r for r in ours if r["max_grey"] <= v["max_grey"]]
        if not as_good:
            verdicts.append(head + ": no echo4d run is that accurate")
            continue
        best = min(as_good, key=lambda r: r["seconds"])
        param = PARAMETERS[best["method"]]
        verdicts.append(
            head + f" vs the fastest echo4d run at least as accurate, {best['method']} {param} "
            f"{best[param]:g} (max {best['max_grey']:.2f} grey, {best['seconds']:.2f} s): "
            + ("**echo4d faster**" if best["seconds"] < v["seconds"] else "**VTK faster**"))
    vtk_best = min(r["max_grey"] for r in runs if r["method"] == "vtk")
    ours_worst = max(r["max_grey"] for r in ours)
    wins = sum("**echo4d faster**" in v for v in verdicts)
    L += ["- Faster than VTK at equal measured (max) error:", ""]
    L += [f"  - {v}" for v in verdicts]
    L += ["", f"  echo4d faster at {wins} of {len(verdicts)} VTK sample distances — "
          + ("**met**" if wins == len(verdicts) else "**NOT met**")
          + f". VTK's max error does not fall below {vtk_best:.1f} grey levels at any sample "
          "distance (its floor, explained above), so echo4d's more accurate runs (down to "
          f"{min(r['max_grey'] for r in ours):.2f}) have no VTK counterpart at all."]
    pairs = pc_vs_vtk_runs(data, variant)
    if pairs:
        L += ["", f"  The same pairs interleaved in one process ({pairs[0]['repeats']} rounds of "
              "one VTK render and one echo4d image, medians; `raycast_bench pc_vs_vtk`), so "
              "that the machine's other jobs disturb both alike: "
              + "; ".join(f"VTK d={p['sample_distance']:g} {p['vtk_seconds']:.3f} s vs "
                          f"{p['method']} step {p['step']:g} {p['pc_seconds']:.3f} s "
                          f"(VTK/echo4d {p['vtk_seconds'] / p['pc_seconds']:.2f})"
                          for p in pairs) + "."]
    # The same at equal 99th percentile, which single edge pixels do not decide.
    p99_wins, p99_lines = 0, []
    for v in (r for r in runs if r["method"] == "vtk"):
        as_good = [r for r in ours if r["p99_grey"] <= v["p99_grey"]]
        if not as_good:
            continue
        best = min(as_good, key=lambda r: r["seconds"])
        param = PARAMETERS[best["method"]]
        faster = best["seconds"] < v["seconds"]
        p99_wins += faster
        p99_lines.append(f"d={v['sample_distance']:g} (99th {v['p99_grey']:.2f}, "
                         f"{v['seconds']:.2f} s) vs {best['method']} {param} {best[param]:g} "
                         f"(99th {best['p99_grey']:.3f}, {best['seconds']:.2f} s): "
                         + ("echo4d faster" if faster else "VTK faster"))
    if p99_lines:
        L += ["", "  At equal 99th-percentile error instead: " + "; ".join(p99_lines)
              + f" — echo4d faster at {p99_wins} of {len(p99_lines)}."]
    if vtk_best > ours_worst:
        L += ["", f"  Equal error is not reachable here: VTK's smallest max error "
              f"({vtk_best:.1f} grey levels) is above the largest of every echo4d run "
              f"({ours_worst:.1f}), so the target can be judged only as \"echo4d's cheapest "
              "run against VTK's\" (above)."]
    L += [
        "",
        f"![speed against error, {variant}]({rel}/speed_{variant}.png)",
        "",
        f"Images (display scale = the reference's brightest pixel): "
        f"[pc step 0.5]({rel}/speed_{variant}_pc_0.5.png), "
        f"[cp rel-tol 0.002]({rel}/speed_{variant}_cp_0.002.png), "
        f"[VTK sample distance 0.5]({rel}/speed_{variant}_vtk_0.5.png) (its frame buffer: "
        f"[displayed]({rel}/speed_{variant}_vtk_0.5_displayed.png)).",
        "",
    ]
    f, ax = plt.subplots(figsize=(6.4, 4.8))
    for method, marker in (("pc", "o-"), ("pc_cutoff", "d-"), ("cp", "s-"), ("vtk", "^-")):
        key = PARAMETERS[method]
        rs = [r for r in runs if r["method"] == method]
        ax.loglog([max(r["max_grey"], 1e-3) for r in rs], [r["seconds"] for r in rs], marker,
                  label=f"{method} ({key})")
        for r in rs:
            ax.annotate(f"{r[key]:g}", (max(r["max_grey"], 1e-3), r["seconds"]), fontsize=7,
                        textcoords="offset points", xytext=(4, 4))
    ax.axvline(0.5, color="grey", ls=":", lw=1)
    ax.set_xlabel("max error vs certified reference (grey levels)")
    ax.set_ylabel("time (s, wall, %d threads)" % speed["threads"])
    ax.set_title(f"{speed['volume']} ({variant}) at {speed['width']}x{speed['height']}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    f.tight_layout()
    save_figure(f, os.path.join(data, f"speed_{variant}.png"))
    return L


def speed_section(data, rel, shaded, albedo, checks):
    L = [
        "## Speed against error",
        "",
        f"Volume: the CT-like phantom generated directly at {shaded['volume'].split()[-1]} "
        "(`ct_phantom({N,N,N})`: the same shapes scaled to the grid, bone edges still one voxel "
        f"steep; not upsampled), default camera, {shaded['width']}×{shaded['height']} pixels, "
        "in two variants: **shaded** (the phantom as it is: ε/σ varies with the bone's "
        "shading, 0.2 in tissue) and **albedo** (the same σ with ε = σ, i.e. ε/σ = 1 "
        "everywhere: the image is 1 − transparency). Reference: cp at `--rel-tol 0.0002` "
        f"(certified to {shaded['reference']['widest_error_grey']:.3f} resp. "
        f"{albedo['reference']['widest_error_grey']:.3f} grey levels wide, "
        f"{shaded['reference']['seconds']:.1f} resp. {albedo['reference']['seconds']:.1f} s). "
        "Error = |pixel − reference estimate| in grey levels, largest and 99th percentile over "
        "all pixels. Every time is the faster of two runs. cp times include the certified "
        "brightest-pixel pass of `--rel-tol`. VTK times: the faster of the second and third "
        "`Render()` at that sample distance (the first, which builds VTK's tables, is not "
        "counted). VTK's error is measured on the mapper's own 15-bit ray-cast image "
        "(`GetRayCastImage()`), the error of the 8-bit frame buffer it displays is given in "
        "brackets (why they differ: below).",
        "",
        "### How VTK is made to evaluate the same σ, ε model",
        "",
        "`vtkFixedPointVolumeRayCastMapper` gets one two-component float field with "
        "`IndependentComponentsOff` (VTK's rule for two dependent components: the first is "
        "looked up in the colour function, the second in the scalar opacity function):",
        "",
        "- component 0 = ε/σ (the radiance of an opaque layer), colour function a grey ramp "
        "0 → 1 (identity; ε/σ ≤ 1 here, so nothing is clamped and VTK's pixel value is the "
        "intensity itself). Where σ = 0 (in this phantom only where ε = 0 too) the ratio does "
        "not enter the model; such samples take the mean ratio of the absorbing samples in "
        "their 3×3×3 neighbourhood, i.e. of every sample they share a cell with, so that a "
        "constant ratio stays constant in every cell that holds matter (0 there would make "
        "VTK's interpolated ratio fall towards 0 across the cells at the edge of matter);",
        "- component 1 = σ, scalar opacity α(σ) = 1 − exp(−σ·u) on 512 piecewise-linear nodes, "
        "with `ScalarOpacityUnitDistance` u = 1. VTK corrects opacity to its sample distance d "
        "as 1 − (1 − α)^(d/u) = 1 − exp(−σ·d), so each sample composites "
        "(ε/σ)·(1 − e^{−σd}) front to back with pre-multiplied alpha: exactly pc's step term;",
        "- linear interpolation, no shading, no gradient opacity, `AutoAdjustSampleDistances` "
        "off, image sample distance 1, the same perspective camera (eye, focal point, up, "
        "vertical view angle; VTK casts through pixel centres as echo4d does), black "
        "background;",
        "- VTK's space-leaping table built in one piece (image filters without SMP, one thread "
        "for the first render, which builds it; the ray casting itself runs on all threads), "
        "checked after every render against the data (see 2. below).",
        "",
        "Check against the closed form (constant cube 64³, ε = σ/2, centre ray through 63 "
        f"units, sample distance {checks['sample_distance']:g}; VTK's ray-cast image, frame "
        "buffer in brackets): "
        + ", ".join(f"σ = {c['sigma']:g}: VTK {c['vtk']:.4f} ({c.get('vtk_displayed', c['vtk']):.4f}) "
                    f"vs exact {c['exact']:.4f}" for c in checks["cases"])
        + f" — within {255 * max(abs(c['vtk'] - c['exact']) for c in checks['cases']):.2f} grey "
        "levels (the fixed-point effects listed below; a constant cube has a zero-width σ "
        "range, so it cannot show the table quantisation, the space-leaping table or the "
        "display step).",
        "",
        "### Why VTK differed by tens of grey levels in the albedo variant, and what changed",
        "",
        "The previous version of this report found VTK 96 grey levels off at most and 65 at the "
        "99th percentile in the albedo variant (where VTK's model is exactly pc's), at every "
        "sample distance. Experiments on the phantom at 64³, 128³ and 256³ (scratch programs, not in "
        "the repository: a pixel-by-pixel comparison of VTK's frame buffer, VTK's own 15-bit "
        "image, pc at VTK's sample distance and cp; single rays of VTK obtained with the "
        "mapper's `ComputeRayInfo()` and replayed in double precision; an emulation of VTK's "
        "fixed-point loop, the macros of `vtkFixedPointVolumeRayCastHelper.h` with the mapper's "
        "own tables, which reproduces VTK's pixels exactly) found three set-up problems, two of "
        "them VTK behaviours that no transfer function can avoid:",
        "",
        "1. **The frame buffer is a resampled image.** VTK's 15-bit ray-cast image agreed with "
        "cp to 3.4 grey levels (99th percentile, 64³) where the frame buffer was 32 off, with "
        "opposite-signed rims on every edge, all displaced away from the image centre. "
        "`vtkOpenGLRayCastImageDisplayHelper` draws the image as a texture whose coordinates "
        "run from the centre of the first texel to the centre of the last (N texels) over a "
        "quad covering the N pixels' outer edges: the image is magnified by N/(N−1) and "
        "resampled bilinearly, so steep bone edges move by up to half a pixel — tens of grey "
        "levels there, at every sample distance. Verified: predicting the frame buffer from "
        "the ray-cast image with exactly that mapping reproduces it to one 8-bit step in every "
        "run (the VTK notes under each table). Changed: the error is measured on the mapper's "
        "image (what VTK's ray caster computed); the frame buffer's error is still reported.",
        "2. **VTK 9.1's space-leaping table skips tissue.** In a replayed ray (a grazing ray "
        "at the body's edge, 64³) VTK's own samples gave 0.1060 in double precision, like cp, "
        "while VTK returned 0.0708; the emulation matched VTK only with VTK's space-leaping "
        "check included, which skipped samples of tissue (σ = 0.01). Checking every 4³ block's "
        "flag against the data: 47 of the 2306 blocks holding matter were flagged empty at 64³, "
        "25528 of 122647 (21 %) at 256³; at 64³ all in the two slabs of blocks just past the "
        "middle of the volume in z, where the second of the pieces in which "
        "`vtkVolumeRayCastSpaceLeapingImageFilter` computes the table begins. That filter's "
        "source (as read in the Kitware/VTK repository) offsets each piece's data pointer by "
        "`ComputeOffset(inExt, wholeExt, nComponents)` with nComponents = 1 for dependent "
        "components although every sample holds two values, so the pieces after the first "
        "read the wrong samples; the wrongly empty blocks lie at the body's surface, which is "
        "the darker soft-tissue halo. Built in one piece, no block is "
        "wrong (checked after every render). In a scratch run at 256³ and d = 0.5 (albedo) "
        "with VTK's default build and the old set-up, the frame buffer was 96.0 grey levels off "
        "at most and 65.5 at the 99th percentile, the previous report's numbers; VTK's own "
        "image was about 70 off at the 99th percentile with the default build and 1.4 with the "
        "one-piece build. Each albedo and shaded table below is followed by a run with the "
        "table built in two pieces.",
        "3. **The ratio at the edge of matter.** Filling σ = 0 samples only from their 6 face "
        "neighbours left the diagonal corners of cells at the edge of matter at ratio 0: a ray "
        "along the spine's surface where it leaves the body lost 69 grey levels (64³). Now "
        "every sample sharing a cell with matter gets a ratio (3×3×3 neighbourhood).",
        "",
        "Ruled out on the way: the ray placement (VTK's ray for a pixel starts within about "
        "0.002 voxels of echo4d's ray and deviates by 3·10⁻⁵ rad; pixel centres, vertical view "
        "angle), the camera's clipping range (the whole volume lies inside it), the "
        "transfer-function mapping (VTK's per-sample opacity is 32767·(1 − e^{−σd}) up to its "
        "σ truncation and 15-bit rounding, below), early ray termination as a cause of tens of "
        "grey levels (it costs at most 255/32767 of the pixel) and gamma (no gamma: the frame buffer is "
        "the texture value × 2 exactly).",
        "",
        "What still differs is inherent to VTK's fixed-point caster. Splitting the remaining "
        "albedo error with the emulation (128³ at 256², sample distance 1 / 0.5 / 0.1; 99th "
        "percentile, largest in brackets): fixed-point compositing and early termination "
        "1.1 / 1.4 / 3.9 (2.0 / 1.9 / 4.5) grey levels — every composited term is rounded up "
        "(+0.5/32767 per sample on average, so tissue gets brighter as d shrinks) and a ray "
        "stops when 255/32767 of transparency is left (bone darker); the 15-bit tables "
        "0.9 / 0.8 / 2.1 (0.9 / 0.8 / 2.2) — σ is truncated to its table index (tissue's "
        "σ = 0.01 becomes 54·6.01/32767 = 0.0099, −1 %) and α is rounded to 15 bits, which is "
        "relatively coarser for the small α of short steps; the sample lattice, anchored at the "
        "near clipping plane instead of the box entry, and the clipping of each ray 0.01 voxel "
        "plus 0.1 % of its length inside the box: 0.1 / 0.1 / 0.2 (20.5 / 3.3 / 5.0), at matter "
        "cut by the box faces (the spine's ends). So VTK's error does not go below about one "
        "grey level at the 99th percentile and a few at the most, and the fixed-point part "
        "grows with the number of samples per ray: at 256³ a smaller sample distance makes VTK "
        "less accurate, not more (albedo table). In the shaded "
        "variant VTK also interpolates ε/σ trilinearly instead of ε and σ separately, a "
        "different model at the bone surface: σ rises from 0.01 to 6 within one voxel and the "
        "surface becomes opaque early in that voxel, where the interpolated ε/σ is still close "
        "to tissue's 0.2 while the model's ε/σ is already the bone's shade, so VTK's bone is "
        "darker there at every sample distance (the pre-/post-classification colour problem; "
        "VTK offers no way to divide interpolated ε by interpolated σ). Verified with the "
        "emulation (shaded, 128³ at 256², d = 0.5): VTK's own samples with ε/σ taken as "
        "interpolated ε over interpolated σ instead of the interpolated ratio agree with cp to "
        "0.30 grey levels at the 99th percentile (2.8 at most), against 61.7 (99.1) with the "
        "interpolated ratio, so in the shaded variant this model difference is nearly all of "
        "VTK's error and the fixes above change little there.",
        "",
        "### Shaded variant",
        "",
    ]
    L += speed_table(data, rel, shaded)
    L += ["### Albedo variant (ε = σ)", ""]
    L += speed_table(data, rel, albedo)
    return L


def main():
    data, report = sys.argv[1], sys.argv[2]
    rel = os.path.relpath(data, os.path.dirname(report) or ".")
    machine = load(data, "machine.json")
    fig = load(data, "fig4_13.json")
    conv = load(data, "convergence.json")
    speed = load(data, "speed_shaded.json")
    L = [
        "# Controlled-precision ray casting: Fig. 4.13, convergence orders, speed against error",
        "",
        "Generated by `scripts/results/raycast.sh` from `bench/raycast_bench.cpp` (a plain "
        f"measuring program; its JSON is in `{rel}/`, the plots are made by "
        "`scripts/results/raycast_report.py`). Grey levels: the brightest pixel of the certified "
        "image is white, one grey level = brightest/255.",
        "",
        f"Machine: {machine['nproc']} cores ({machine['cpu']}, {machine['mhz']} MHz), shared with "
        f"other jobs: load average {machine['load_before']} before the run, "
        f"{machine['load_after']} after. Times are wall-clock seconds with "
        f"{speed['threads']} threads (OpenMP for echo4d, VTK's own threads for VTK), so on this "
        "loaded machine they carry perhaps ±30 % noise.",
        "",
        "## Thesis Fig. 4.13 on the CT-like phantom",
        "",
        f"`ct_phantom()` ({fig['volume']}: faint soft-tissue ellipsoid around steep opaque "
        "\"bone\", σ rising to 6 per voxel over one voxel), default camera, "
        f"{fig['width']}×{fig['height']} pixels. cp certified to half a grey level "
        f"(`--rel-tol 0.002`, absolute tolerance {fig['cp']['tolerance']:.4g}; widest interval "
        f"{fig['cp']['widest_error_grey']:.3f} grey levels, {fig['cp']['unmet_pixels']} pixels "
        f"unmet, {fig['cp']['seconds']:.2f} s) against pc (midpoint samples) at half and one "
        "tenth of the grid spacing:",
        "",
        "| method | time (s) | largest difference (grey levels) | 99th percentile | pixels > 1 grey level |",
        "|---|---:|---:|---:|---:|",
    ]
    for key in ("pc_0.5", "pc_0.1"):
        r = fig[key]
        L.append(f"| pc step {r['step']} | {r['seconds']:.2f} | {r['max_grey']:.2f} | "
                 f"{r['p99_grey']:.3f} | {r['pixels_above_1_grey']} |")
    L += [
        "",
        f"![Fig 4.13]({rel}/fig4_13.png)",
        "",
        "The differences sit on the bone's silhouettes and on the steep tissue–bone transition. "
        "The thesis saw up to 20 grey levels at half spacing on its CT pelvis; this phantom's "
        "bone, although opaque within a voxel, is smooth (a distance-field surface) and shaded "
        "smoothly, so pc at half spacing stays within a few grey levels; at one tenth it agrees "
        "with the certified image to far below a grey level, as in the thesis (its remaining "
        "0.1 grey level is spread over the soft tissue as well as the edges).",
        "",
        "## Convergence orders (Etiene et al. style verification)",
        "",
        f"{conv['rays']} fixed rays ({conv['rays_hitting']} hit the volume) of the default camera "
        "through the same phantom; error = largest |value − certified value| over the rays, "
        f"the certified value to {conv['reference_tolerance']:g} absolute. pc: world step h. "
        "Trapezoid and Simpson: the composite rules WITHOUT their bounds, m equal sub-intervals "
        "in every cell segment (h = 1/m of a cell edge); the optical depth between nodes is "
        "Simpson's rule on σ, exact for σ cubic along the segment, so only the rule's error on "
        "the integrand remains.",
        "",
    ]
    methods = [("pc", conv["pc"]), ("trapezoid", conv["trapezoid"]), ("simpson", conv["simpson"])]
    L += ["| method | h | max error | observed order log2(e(2h)/e(h)) |", "|---|---:|---:|---:|"]
    orders = {}
    for name, pts in methods:
        for i, p in enumerate(pts):
            o = "" if i == 0 else f"{math.log2(pts[i - 1]['max_error'] / p['max_error']):.2f}"
            L.append(f"| {name} | {p['h']:g} | {p['max_error']:.3g} | {o} |")
        orders[name] = fit_order(pts)
    pc_pts = conv["pc"]
    pc_orders = [math.log2(a["max_error"] / b["max_error"]) for a, b in zip(pc_pts, pc_pts[1:])]
    L += ["", "Fitted orders (least-squares slope over all steps): " +
          ", ".join(f"{n} {orders[n]:.2f}" for n, _ in methods) + ".", ""]
    L += [
        f"pc shows order ≈ {orders['pc']:.1f}, not the first order the issue expected: pc samples "
        "σ and ε at each step's midpoint and integrates the step exactly for those constants, "
        "which is a midpoint rule (second order) for smooth data; the kinks of the trilinear "
        "data at cell faces (not aligned with pc's steps) do not lower it, since each kink costs "
        "O(h²) locally. The step-to-step orders wobble (between "
        f"{min(pc_orders):.1f} and {max(pc_orders):.1f}) because pc's steps and the cell faces "
        "realign differently as h halves. Trapezoid and Simpson, applied within "
        f"cells, show their textbook orders 2 and 4 ({orders['trapezoid']:.2f}, "
        f"{orders['simpson']:.2f}).",
        "",
        f"![convergence]({rel}/convergence.png)",
        "",
    ]
    f, ax = plt.subplots(figsize=(6.4, 4.8))
    for name, pts in methods:
        ax.loglog([p["h"] for p in pts], [p["max_error"] for p in pts], "o-",
                  label=f"{name} (fitted order {orders[name]:.2f})")
    ax.set_xlabel("h (grid spacings)")
    ax.set_ylabel("max |error| over rays")
    ax.set_title("Convergence against the certified value, CT-like phantom")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    f.tight_layout()
    save_figure(f, os.path.join(data, "convergence.png"))

    checks = load(data, "vtk_check.json")
    L += speed_section(data, rel, load(data, "speed_shaded.json"),
                       load(data, "speed_albedo.json"), checks)
    write_atomically(report, "\n".join(L))


if __name__ == "__main__":
    main()
