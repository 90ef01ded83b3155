"""Table and plots for docs/results/knobs.md from one comparison report.json (scripts/results/knobs.sh).

usage: knobs_report.py REPORT.json OUT_DIR   (writes OUT_DIR/speed_vs_p99.png, speed_vs_max.png;
the Markdown table goes to stdout)
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

report = json.load(open(sys.argv[1]))
out_dir = sys.argv[2]
phase = report["phases"][0]
rows = phase["methods"]
reference = rows[0]

print(f"Reference `{reference['method']}`: {reference['seconds']:.2f} s, widest certified interval "
      f"{reference.get('certified_width_grey', 0):.3f} grey levels, "
      f"{int(reference.get('unmet_pixels', 0))} pixels unmet.")
print()
print("| method (knobs) | time s | of which setup s | max err | mean err | p99 err | certified width | memory MB |")
print("|---|---|---|---|---|---|---|---|")
for m in rows[1:]:
    width = f"{m['certified_width_grey']:.3f}" if m["certified"] else "-"
    total = m["seconds"] + m["setup_seconds"]
    print(f"| `{m['method']}` | {total:.3f} | {m['setup_seconds']:.3f} | {m['max_error_grey']:.2f} | "
          f"{m['mean_error_grey']:.3f} | {m['p99_error_grey']:.2f} | {width} | "
          f"{m['memory_bytes'] / 1e6:.1f} |")

families = {}
for m in rows[1:]:
    family = m["method"].split(":")[0]
    if "cutoff=" in m["method"]:
        family += " (early termination)"  # a different trade-off: its own line
    families.setdefault(family, []).append(m)

for key, name, label in (("p99_error_grey", "speed_vs_p99.png", "99th-percentile error"),
                         ("max_error_grey", "speed_vs_max.png", "largest error")):
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for family, ms in families.items():
        xs = [m["seconds"] + m["setup_seconds"] for m in ms]
        # Errors of 0 cannot sit on a log axis: show them at a floor (1e-3 grey), labelled.
        ys = [max(m[key], 1e-3) for m in ms]
        ax.plot(xs, ys, "o-", label=family)
        for m, x, y in zip(ms, xs, ys):
            knobs = m["method"].partition(":")[2].replace(":", " ") or "default"
            ax.annotate(knobs, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    # The reference's own time, and its certified width: errors below that width are not
    # resolved (the exact value can be anywhere in the interval).
    ax.axvline(reference["seconds"], color="grey", ls=":", lw=1, label="reference time")
    ax.axhline(reference.get("certified_width_grey", 0) or 1e-3, color="grey", ls="--", lw=1,
               label="reference certified width")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time per image, s (render + resampling)")
    ax.set_ylabel(f"{label} against certified cylcp, grey levels")
    ax.set_title(f"Speed against error, phase {phase['phase']}, "
                 f"{report['image_size'][0]}x{report['image_size'][1]}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(f"{out_dir}/{name}", dpi=110)
    plt.close(fig)
