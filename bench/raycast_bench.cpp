// Issue 4's ray-casting evidence, a plain measuring program (not a test; wall-clock times on a
// shared machine). Three modes, each writing one JSON file (and PNGs) into OUTDIR:
//
//   raycast_bench fig4_13 OUTDIR [W H]
//     Thesis Fig. 4.13 on the CT-like phantom (192×112×73): cp certified to half a grey level
//     (relative tolerance 0.002 of the brightest pixel) against pc at 0.5 and 0.1 of the grid
//     spacing; difference montage and the largest differences in grey levels.
//   raycast_bench convergence OUTDIR
//     Convergence orders on a fixed set of rays through the same phantom, against a certified
//     value: pc as its step halves, and the composite trapezoid and Simpson rules WITHOUT their
//     bounds (fixed number of sub-intervals per cell segment) as that number doubles.
//   raycast_bench speed OUTDIR [N W [shaded|albedo]]
//     Speed against error on the CT-like phantom generated at N³ (default 256) rendered at W×W
//     (default 512): pc at several steps, cp at several relative tolerances, and VTK's
//     vtkFixedPointVolumeRayCastMapper at several sample distances, all against a certified
//     reference. Needs an X display (run under xvfb-run -a).
//   raycast_bench cp_ratio OUTDIR [N W [shaded|albedo]]
//     Only the target ratio of `speed`: cp at --rel-tol 0.002 against pc at step 0.5 on the same
//     volume and camera (no reference, no VTK, no X display), appended as one line to
//     OUTDIR/cp_ratio.jsonl: repeated runs for a median on a loaded machine, and profiling.
//   raycast_bench vtk_check OUTDIR
//     VTK's set-up against the closed form on constant volumes (X display needed).
//   raycast_bench pc_quick OUTDIR [N W [shaded|albedo] [REPEATS]]
//     pc alone, side by side with the implementation before its lean coarse walk and sampler
//     (a copy kept here, bench_legacy_cast_pc): CPU and wall seconds per image at the table's
//     steps, with and without early termination, alternating old and new REPEATS times (default
//     3), medians and ratios, and the check that both give the same image bit for bit. No
//     reference, no VTK, no X display: for iterating (writes nothing to OUTDIR).
//   raycast_bench pc_vs_vtk OUTDIR [N W [shaded|albedo] [REPEATS]]
//     The table's albedo verdict pairs timed in one run, interleaved REPEATS times (default 5):
//     VTK at sample distances 1 and 0.5 against pc_cutoff at steps 2 and 1 (the fastest echo4d
//     runs at least as accurate in `speed`), with the earlier pc (bench_legacy_cast_pc) as
//     well; medians of wall seconds and ratios, appended as one line per pair (without the
//     earlier pc) to OUTDIR/pc_vs_vtk.jsonl. Needs an X display (xvfb-run -a).
//   raycast_bench pc_profile OUTDIR N W shaded|albedo STEP CUTOFF REPEATS
//     Only echo4d's pc at one step, REPEATS images: a clean target for `perf record`.
//
// Grey levels: an image is displayed with the brightest pixel of the certified reference (B)
// as white, so one grey level is B/255 of intensity.
#include <omp.h>
#include <vtkCamera.h>
#include <vtkColorTransferFunction.h>
#include <vtkFixedPointRayCastImage.h>
#include <vtkFixedPointVolumeRayCastMapper.h>
#include <vtkFloatArray.h>
#include <vtkImageData.h>
#include <vtkMultiThreader.h>
#include <vtkNew.h>
#include <vtkPiecewiseFunction.h>
#include <vtkPointData.h>
#include <vtkRenderWindow.h>
#include <vtkRenderer.h>
#include <vtkThreadedImageAlgorithm.h>
#include <vtkUnsignedCharArray.h>
#include <vtkVolume.h>
#include <vtkVolumeProperty.h>
#include <vtkWindowToImageFilter.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "recon/methods/registry.h"
#include "recon/rectilinear/rect_raycast.h"
#include "recon/rectilinear/rect_traversal.h"
#include "render/image_driver.h"
#include "render/image_io.h"
#include "render/montage.h"
#include "render/util/atomic_file.h"
#include "tests/support/synthetic_volumes.h"

namespace {

using echo4d::grid::RectVolume;
using echo4d::recon::CpOptions;
using echo4d::render::Camera;
using echo4d::render::Image;
using echo4d::render::PcOptions;
using echo4d::render::Ray;
namespace fs = std::filesystem;

double seconds(const std::function<void()>& work) {
  const auto start = std::chrono::steady_clock::now();
  work();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// The faster of two runs: the machine is shared, and the minimum is the least disturbed.
double best_of_two(const std::function<void()>& work) {
  const double first = seconds(work);
  return std::min(first, seconds(work));
}

std::string num(double v) {
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, "%.9g", v);
  return buffer;
}

// Per-pixel |a − b| in grey levels (one grey level = brightest / 255).
struct GreyError {
  double max = 0;
  double p99 = 0;
  long above_one = 0;  // pixels differing by more than 1 grey level
};

GreyError grey_error(const std::vector<float>& a, const std::vector<float>& b, double brightest) {
  std::vector<double> d(a.size());
  GreyError e;
  for (std::size_t i = 0; i < a.size(); ++i) {
    d[i] = 255.0 * std::abs(double(a[i]) - double(b[i])) / brightest;
    e.max = std::max(e.max, d[i]);
    if (d[i] > 1) ++e.above_one;
  }
  const std::size_t k = std::min(d.size() - 1, std::size_t(0.99 * double(d.size())));
  std::nth_element(d.begin(), d.begin() + long(k), d.end());
  e.p99 = d[k];
  return e;
}

std::string error_json(const GreyError& e) {
  return "\"max_grey\": " + num(e.max) + ", \"p99_grey\": " + num(e.p99) +
         ", \"pixels_above_1_grey\": " + std::to_string(e.above_one);
}

// A registered method prepared on a volume (its occupancy grid built once, outside the timing).
struct Registered {
  const echo4d::methods::Method* method = nullptr;
  std::unique_ptr<echo4d::methods::Prepared> prepared;
};

// The registry's method `name` prepared on a scene; `step` (> 0): pc's world step knob.
Registered registered(const echo4d::methods::Scene& scene, const std::string& name,
                      double step = 0) {
  Registered r;
  r.method = echo4d::methods::MethodRegistry::builtin().find(name);
  echo4d::methods::MethodSpec spec = r.method->parse(name);
  if (step > 0) spec.knobs.emplace_back("step", step);  // exactly this double, no text round trip
  r.prepared = r.method->prepare(scene, spec, echo4d::methods::MethodDefaults{});
  return r;
}

// The registry's pc at `step` (world units) on a volume.
Image render_pc(const Registered& pc, const Camera& camera, int w, int h) {
  return pc.method->render(*pc.prepared, echo4d::methods::RenderRequest(camera, w, h)).image;
}

// cp with a relative tolerance, as `echo4d render --rel-tol` does it: the certified brightest-
// pixel pass first (its time counts), then the image; through the registry's cp.
struct CpRun {
  Image image;
  double tolerance = 0;
  double seconds = 0;
  echo4d::render::RenderStats stats;
};

CpRun render_cp_relative(const Registered& cp, const Camera& camera, int w, int h,
                         double relative) {
  CpRun run;
  run.seconds = best_of_two([&] {
    echo4d::methods::RenderRequest request(camera, w, h);
    run.tolerance = cp.method->anchor_tolerance(*cp.prepared, request, relative);
    request.tolerance = run.tolerance;
    echo4d::methods::MethodImage out = cp.method->render(*cp.prepared, request);
    run.image = std::move(out.image);
    run.stats = out.stats;
  });
  return run;
}

// ---------------------------------------------------------------------------------------------
int fig4_13(const fs::path& out, int w, int h) {
  const RectVolume volume = echo4d::recon::ct_phantom();
  const Camera camera = Camera::framing(volume.bounds(), double(w) / h);
  const echo4d::methods::Scene scene(volume);
  const CpRun cp = render_cp_relative(registered(scene, "cp"), camera, w, h, 0.002);
  const double brightest = echo4d::render::brightest(cp.image);
  std::string json = "{\n  \"volume\": \"ct_phantom 192x112x73\", \"width\": " + std::to_string(w) +
                     ", \"height\": " + std::to_string(h) + ",\n  \"camera\": \"" +
                     camera.to_string() + "\", \"brightest\": " + num(brightest) +
                     ",\n  \"cp\": {\"rel_tol\": 0.002, \"tolerance\": " + num(cp.tolerance) +
                     ", \"seconds\": " + num(cp.seconds) +
                     ", \"widest_error_grey\": " + num(255 * cp.stats.widest_error / brightest) +
                     ", \"unmet_pixels\": " + std::to_string(cp.stats.unmet_pixels) + "}";
  std::vector<Image> pcs, diffs;
  std::vector<double> max_grey;
  const std::vector<double> steps = {0.5, 0.1};
  for (double step : steps) {
    double t = 0;
    Image pc;
    const Registered method = registered(scene, "pc", step);
    t = best_of_two([&] { pc = render_pc(method, camera, w, h); });
    const GreyError e = grey_error(pc.layer("estimate"), cp.image.layer("estimate"), brightest);
    json += ",\n  \"pc_" + num(step) + "\": {\"step\": " + num(step) + ", \"seconds\": " + num(t) +
            ", " + error_json(e) + "}";
    std::printf("fig4_13: pc step %g: max %.2f grey levels, %ld pixels > 1 grey (%.1f s)\n", step,
                e.max, e.above_one, t);
    max_grey.push_back(e.max);
    diffs.push_back(echo4d::render::absolute_difference(pc, "estimate", cp.image, "estimate"));
    pcs.push_back(std::move(pc));
  }
  json += "\n}\n";
  echo4d::write_text_atomically(out / "fig4_13.json", json);

  // Each difference tile is scaled to its own largest difference (white = that many grey
  // levels, in the caption) so both are visible; cp's interval width has white = 1 grey level.
  const double grey = brightest / 255;
  char white[2][64];
  for (int i = 0; i < 2; ++i)
    std::snprintf(white[i], sizeof white[i], "white = %.2f grey levels", max_grey[i]);
  std::vector<echo4d::render::MontageTile> tiles = {
      {&cp.image, "estimate", brightest, "cp rel-tol 0.002", "certified +-0.5 grey"},
      {&pcs[0], "estimate", brightest, "pc step 0.5", ""},
      {&pcs[1], "estimate", brightest, "pc step 0.1", ""},
      {&cp.image, "error", 1 * grey, "cp upper-lower", "white = 1 grey level"},
      {&diffs[0], "difference", max_grey[0] * grey, "|pc 0.5 - cp|", white[0]},
      {&diffs[1], "difference", max_grey[1] * grey, "|pc 0.1 - cp|", white[1]},
  };
  echo4d::render::write_montage(out / "fig4_13.png", tiles, 3,
                                "Fig 4.13: CT-like phantom 192x112x73, cp vs pc");
  std::printf("fig4_13: cp tolerance %.3g, %.1f s\n", cp.tolerance, cp.seconds);
  return 0;
}

// ---------------------------------------------------------------------------------------------
// Composite Newton–Cotes along one ray WITHOUT bounds: each cell segment (where σ and ε are
// cubic polynomials of t, being trilinear along a line) gets m equal sub-intervals; the optical
// depth between nodes is Simpson's rule on σ, exact for a cubic (up to rounding), so the only
// error left is the rule's error on f(t) = ε(t)·exp(−∫σ), whose order we measure.
struct Trilinear {
  const echo4d::render::CellValues& cell;
  Eigen::Vector3d from, to;
  std::pair<double, double> at(double s) const {  // (σ, ε) at fraction s of the segment
    const Eigen::Vector3d p = from + s * (to - from);
    double sigma = 0, emission = 0;
    for (int c = 0; c < 8; ++c) {
      const double wx = (c & 1) ? p.x() : 1 - p.x();
      const double wy = (c & 2) ? p.y() : 1 - p.y();
      const double wz = (c & 4) ? p.z() : 1 - p.z();
      sigma += wx * wy * wz * cell.sigma[c];
      emission += wx * wy * wz * cell.emission[c];
    }
    return {sigma, emission};
  }
};

double composite_ray(const RectVolume& volume, const Ray& ray, int m, bool simpson) {
  double intensity = 0, transparency = 1;
  echo4d::recon::traverse(volume, ray, [&](const echo4d::recon::CellSegment& s) {
    const echo4d::render::CellValues cell = volume.cell_unchecked(s.cell[0], s.cell[1], s.cell[2]);
    const Trilinear line{cell, s.from, s.to};
    const double length = s.length(), h = length / m;
    double depth = 0, sum = 0;
    auto [sigma_prev, emission_prev] = line.at(0);
    sum += emission_prev * (simpson ? 1.0 : 0.5);
    for (int i = 1; i <= m; ++i) {
      const auto [sigma_mid, unused] = line.at((i - 0.5) / m);
      (void)unused;
      const auto [sigma, emission] = line.at(double(i) / m);
      depth += h / 6 * (sigma_prev + 4 * sigma_mid + sigma);
      const double f = emission * std::exp(-depth);
      const double weight = simpson ? (i == m ? 1.0 : (i % 2 ? 4.0 : 2.0)) : (i == m ? 0.5 : 1.0);
      sum += weight * f;
      sigma_prev = sigma;
    }
    intensity += transparency * sum * (simpson ? h / 3 : h);
    transparency *= std::exp(-depth);
  });
  return intensity;
}

// Bypasses the registry: single rays (cast_cp, cast_pc) and an unbounded rule of its own.
int convergence(const fs::path& out) {
  const RectVolume volume = echo4d::recon::ct_phantom();
  const int w = 192, h = 112;
  const Camera camera = Camera::framing(volume.bounds(), double(w) / h);
  std::vector<Ray> rays;
  for (int y = 2; y < h; y += 8)
    for (int x = 2; x < w; x += 8) rays.push_back(camera.pixel_ray(x, y, w, h));
  // Reference: certified to 1e-11 absolute per ray, far below every error measured here.
  std::vector<double> reference(rays.size());
  double brightest = 0;
  long hits = 0;
#pragma omp parallel for schedule(dynamic) reduction(max : brightest) reduction(+ : hits)
  for (std::size_t r = 0; r < rays.size(); ++r) {
    const auto cp = echo4d::recon::cast_cp(volume, rays[r], CpOptions{1e-11});
    reference[r] = cp.intensity.estimate;
    brightest = std::max(brightest, cp.intensity.lower);
    if (cp.segments > 0) ++hits;
  }
  const auto max_error = [&](const std::function<double(const Ray&)>& method) {
    double worst = 0;
#pragma omp parallel for schedule(dynamic) reduction(max : worst)
    for (std::size_t r = 0; r < rays.size(); ++r)
      worst = std::max(worst, std::abs(method(rays[r]) - reference[r]));
    return worst;
  };
  std::string json =
      "{\n  \"volume\": \"ct_phantom 192x112x73\", \"rays\": " + std::to_string(rays.size()) +
      ", \"rays_hitting\": " + std::to_string(hits) +
      ", \"reference_tolerance\": 1e-11, \"brightest\": " + num(brightest);
  json += ",\n  \"pc\": [";
  for (int k = 0; k <= 8; ++k) {
    const double step = std::ldexp(1.0, -k);
    const double e = max_error([&](const Ray& ray) {
      return echo4d::recon::cast_pc(volume, ray, PcOptions{step}).intensity;
    });
    json +=
        std::string(k ? ", " : "") + "{\"h\": " + num(step) + ", \"max_error\": " + num(e) + "}";
    std::printf("convergence: pc h %g: %.3g\n", step, e);
  }
  for (bool simpson : {false, true}) {
    json += std::string("],\n  \"") + (simpson ? "simpson" : "trapezoid") + "\": [";
    for (int k = simpson ? 1 : 0; k <= (simpson ? 7 : 8); ++k) {
      const int m = 1 << k;
      const double e =
          max_error([&](const Ray& ray) { return composite_ray(volume, ray, m, simpson); });
      // h = the sub-interval length of a segment crossing a whole cell edge (spacing 1 / m).
      json += std::string(k == (simpson ? 1 : 0) ? "" : ", ") + "{\"h\": " + num(1.0 / m) +
              ", \"subintervals\": " + std::to_string(m) + ", \"max_error\": " + num(e) + "}";
      std::printf("convergence: %s m %d: %.3g\n", simpson ? "simpson" : "trapezoid", m, e);
    }
  }
  json += "]\n}\n";
  echo4d::write_text_atomically(out / "convergence.json", json);
  return 0;
}

// ---------------------------------------------------------------------------------------------
// VTK's fixed-point ray caster on the same σ, ε model. Two dependent components (VTK's rule for
// IndependentComponents off with 2 components: the first is looked up in the colour function,
// the second in the scalar opacity function):
//   component 0 = ε/σ (the emitted radiance of an opaque layer; see emission_over_absorption
//                 for samples with σ = 0), colour = grey
//                 ramp 0 → 1 (identity; ε/σ ≤ 1 in this phantom),
//   component 1 = σ, scalar opacity α(σ) = 1 − exp(−σ·u) with u = ScalarOpacityUnitDistance = 1:
//                 VTK corrects it to the sample distance d as 1 − (1 − α)^(d/u) = 1 − exp(−σ d),
//                 so each VTK sample composites (ε/σ)(1 − e^{−σd}), exactly pc's per-step term.
// What still differs: ε/σ is interpolated (VTK interpolates components, then looks up) where
// pc and cp interpolate ε and σ separately; α(σ) is a piecewise-linear function (512 nodes) and
// both functions are tabulated by the mapper (float scalars truncated to 15-bit table indices,
// 15-bit fixed-point colour and opacity, each composited term rounded up); its samples lie on
// a lattice anchored at the near clipping plane, not at the box entry; its early ray
// termination near full opacity. See VtkScene for the two set-up problems that used to hide
// all of this behind tens of grey levels (VTK's display step and its space-leaping table).
// ε/σ per sample for VTK's colour component. Where σ = 0 (and so ε = 0 in the volumes used
// here) the ratio is undefined and does not enter the model; taking 0 there would make VTK's
// interpolated ratio fall towards 0 across every cell at the edge of absorbing matter, so
// emission there would scale like (fraction)² instead of linearly — grazing rays along the
// body's surface then lose tens of grey levels. Instead such a sample takes the mean ratio of
// the absorbing samples in its 3×3×3 neighbourhood (0 if none), i.e. of every sample it shares
// a cell with: a constant ratio (ε = κσ) then stays exactly constant in every cell that holds
// matter. (Only the 6 face neighbours, as before, left the diagonal corners of such cells at 0:
// −69 grey levels on a ray along the spine's surface where it leaves the body, 64³ albedo.)
std::vector<float> emission_over_absorption(const RectVolume& volume) {
  const auto& dims = volume.dims();
  std::vector<float> ratio(volume.sample_count(), 0.0f);
  for (std::size_t i = 0; i < ratio.size(); ++i) {
    const double s = volume.sigma_values()[i];
    if (s > 0) ratio[i] = float(volume.emission_values()[i] / s);
  }
  std::vector<float> filled = ratio;
#pragma omp parallel for schedule(static)
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        if (volume.sigma(i, j, k) > 0) continue;
        double sum = 0;
        int count = 0;
        for (int c = std::max(k - 1, 0); c <= std::min(k + 1, dims[2] - 1); ++c)
          for (int b = std::max(j - 1, 0); b <= std::min(j + 1, dims[1] - 1); ++b)
            for (int a = std::max(i - 1, 0); a <= std::min(i + 1, dims[0] - 1); ++a)
              if (volume.sigma(a, b, c) > 0) {
                sum += ratio[volume.index(a, b, c)];
                ++count;
              }
        if (count > 0) filled[volume.index(i, j, k)] = float(sum / count);
      }
  return filled;
}

// Two problems of the set-up, not of VTK's model, used to dominate the comparison (tens of grey
// levels at every sample distance; found by replaying single rays of the mapper,
// docs/results/raycast.md says how):
//  - The frame buffer is not the ray caster's result. The mapper casts one ray per pixel centre
//    into a 15-bit image and vtkOpenGLRayCastImageDisplayHelper then draws it as a texture whose
//    texel centres 0 … N−1 are spread over the N pixels' outer edges, i.e. magnified by
//    N/(N−1) and bilinearly resampled (plus 8-bit quantisation): bone edges move by up to half
//    a pixel. So render() reads the mapper's own image (GetRayCastImage()); the frame buffer is
//    kept only to report what a user would see.
//  - VTK 9.1's space-leaping table (vtkVolumeRayCastSpaceLeapingImageFilter) is wrong for
//    dependent components when it is computed in pieces: each piece's data pointer is offset by
//    ComputeOffset(…, nComponents) with nComponents = 1 although every sample holds 2 values,
//    so pieces other than the first read the wrong samples and some 4³ blocks that hold matter
//    are flagged empty; the caster skips their samples (21 % of the non-empty blocks of the
//    256³ phantom with VTK's default SMP pieces). Building it in one piece avoids that: SMP
//    off for image filters (their pieces are then one per thread) and one thread for the first
//    render, which builds it; later renders only refresh its flags from the cached minima and
//    maxima. wrongly_empty_blocks() checks the result after every render.
struct VtkScene {
  // Constructed before the mapper, whose constructor creates the space-leaping filter.
  struct NoSmpImageFilters {
    NoSmpImageFilters() { vtkThreadedImageAlgorithm::SetGlobalDefaultEnableSMP(false); }
  } no_smp;
  vtkNew<vtkImageData> data;
  vtkNew<vtkFixedPointVolumeRayCastMapper> mapper;
  vtkNew<vtkVolume> actor;
  vtkNew<vtkRenderer> renderer;
  vtkNew<vtkRenderWindow> window;

  // single_piece_space_leaping = false builds the table in pieces, one per thread (SMP is off
  // here too, so fewer pieces than VTK's default SMP build): only to measure what that costs.
  VtkScene(const RectVolume& volume, const Camera& camera, int w, int h,
           bool single_piece_space_leaping = true) {
    const auto& dims = volume.dims();
    data->SetDimensions(dims[0], dims[1], dims[2]);
    data->SetOrigin(volume.origin().data());
    data->SetSpacing(volume.spacing().data());
    vtkNew<vtkFloatArray> values;
    values->SetNumberOfComponents(2);
    values->SetNumberOfTuples(vtkIdType(volume.sample_count()));
    const std::vector<float> ratio = emission_over_absorption(volume);
    double sigma_max = 0;
    for (std::size_t i = 0; i < volume.sample_count(); ++i) {
      const double s = volume.sigma_values()[i];
      values->SetTypedComponent(vtkIdType(i), 0, ratio[i]);
      values->SetTypedComponent(vtkIdType(i), 1, float(s));
      sigma_max = std::max(sigma_max, s);
    }
    values->SetName("ratio_sigma");
    data->GetPointData()->SetScalars(values);

    vtkNew<vtkColorTransferFunction> colour;
    colour->AddRGBPoint(0, 0, 0, 0);
    colour->AddRGBPoint(1, 1, 1, 1);
    vtkNew<vtkPiecewiseFunction> opacity;
    constexpr int kNodes = 512;
    for (int i = 0; i <= kNodes; ++i) {
      const double s = sigma_max * i / kNodes;
      opacity->AddPoint(s, 1 - std::exp(-s));
    }
    vtkNew<vtkVolumeProperty> property;
    property->IndependentComponentsOff();
    property->SetColor(colour);
    property->SetScalarOpacity(opacity);
    property->SetScalarOpacityUnitDistance(1.0);
    property->SetInterpolationTypeToLinear();
    property->ShadeOff();

    mapper->SetInputData(data);
    mapper->SetAutoAdjustSampleDistances(0);
    mapper->SetLockSampleDistanceToInputSpacing(0);
    mapper->SetImageSampleDistance(1.0);
    actor->SetMapper(mapper);
    actor->SetProperty(property);
    renderer->AddVolume(actor);
    renderer->SetBackground(0, 0, 0);
    vtkCamera* c = renderer->GetActiveCamera();
    const Eigen::Vector3d at = camera.eye() + camera.forward();
    c->SetPosition(camera.eye().data());
    c->SetFocalPoint(at.data());
    c->SetViewUp(camera.up().data());
    c->SetViewAngle(camera.fov_degrees());
    renderer->ResetCameraClippingRange();
    window->SetOffScreenRendering(1);
    window->SetSize(w, h);
    window->AddRenderer(renderer);

    // The render that builds the space-leaping table, on one thread (see above). The thread
    // limit lowers each threader's count for good, so the mapper's is set again afterwards.
    const int thread_limit = vtkMultiThreader::GetGlobalMaximumNumberOfThreads();
    if (single_piece_space_leaping) vtkMultiThreader::SetGlobalMaximumNumberOfThreads(1);
    window->Render();
    vtkMultiThreader::SetGlobalMaximumNumberOfThreads(thread_limit);
    mapper->SetNumberOfThreads(omp_get_max_threads());
  }

  // Blocks of VTK's space-leaping table flagged empty although a sample of theirs (samples
  // 4b … 4b+4 along each axis) has a non-zero entry in VTK's own opacity table: their samples
  // would be skipped. Must be 0.
  long wrongly_empty_blocks() { return scan_blocks(true); }
  long blocks_with_matter() { return scan_blocks(false); }

  long scan_blocks(bool only_flagged_empty) {
    const int* dims = data->GetDimensions();
    const auto* values =
        static_cast<const float*>(data->GetPointData()->GetScalars()->GetVoidPointer(0));
    const unsigned short* opacity = mapper->GetScalarOpacityTable(0);
    const float scale = mapper->GetTableScale()[1], shift = mapper->GetTableShift()[1];
    int blocks[3];
    for (int a = 0; a < 3; ++a) blocks[a] = (dims[a] - 2) / 4 + 1;
    long count = 0;
#pragma omp parallel for collapse(2) reduction(+ : count) schedule(static)
    for (int bz = 0; bz < blocks[2]; ++bz)
      for (int by = 0; by < blocks[1]; ++by)
        for (int bx = 0; bx < blocks[0]; ++bx) {
          bool matter = false;
          for (int k = 4 * bz; k <= std::min(4 * bz + 4, dims[2] - 1) && !matter; ++k)
            for (int j = 4 * by; j <= std::min(4 * by + 4, dims[1] - 1) && !matter; ++j)
              for (int i = 4 * bx; i <= std::min(4 * bx + 4, dims[0] - 1) && !matter; ++i) {
                const std::size_t n = (std::size_t(k) * dims[1] + j) * dims[0] + i;
                // VTK's own table index: the truncation of (σ + shift)·scale
                matter = opacity[static_cast<unsigned short>(scale * (values[2 * n + 1] + shift))];
              }
          unsigned int block[3] = {unsigned(bx), unsigned(by), unsigned(bz)};
          if (matter && (!only_flagged_empty || !mapper->CheckMinMaxVolumeFlag(block, 0))) ++count;
        }
    return count;
  }

  struct Frame {
    std::vector<float> cast;       // the mapper's ray-cast image, 15-bit, row 0 at the top
    std::vector<float> displayed;  // the frame buffer (8-bit, after VTK's texture display)
    long wrong_blocks = 0;         // wrongly_empty_blocks() after this render
    // Largest |frame buffer − prediction from the ray-cast image| in 8-bit steps, predicting
    // with the display helper's texture mapping (N/(N−1) magnification, bilinear) and, for
    // contrast, with one texel per pixel: evidence for the first problem above.
    int display_model_steps = 0, identity_model_steps = 0;
  };

  // Renders at sample distance d; grey values in [0, 1] per pixel (colour = ε/σ unscaled, so
  // a value is the intensity itself).
  Frame render(double d, double* seconds_taken) {
    mapper->SetSampleDistance(static_cast<float>(d));
    window->Render();  // warm-up: table building for the new distance is not counted
    *seconds_taken = best_of_two([&] { window->Render(); });
    const int* size = window->GetSize();
    const std::size_t w = std::size_t(size[0]), h = std::size_t(size[1]);
    Frame frame;
    frame.cast.assign(w * h, 0.0f);
    frame.displayed.assign(w * h, 0.0f);
    // The ray-cast image: RGBA, VTKKW_FP_SCALE (32767) = 1, its in-use part placed at the
    // image origin of the viewport, rows from the bottom; no ray was cast outside it.
    vtkFixedPointRayCastImage* cast = mapper->GetRayCastImage();
    int origin[2], in_use[2], memory[2];
    cast->GetImageOrigin(origin);
    cast->GetImageInUseSize(in_use);
    cast->GetImageMemorySize(memory);
    const unsigned short* rgba = cast->GetImage();
    const auto texel = [&](int i, int j) {
      return double(rgba[4 * (std::size_t(j) * std::size_t(memory[0]) + std::size_t(i))]);
    };
    for (int j = 0; j < in_use[1]; ++j)
      for (int i = 0; i < in_use[0]; ++i) {
        const std::size_t x = std::size_t(origin[0] + i), y = std::size_t(origin[1] + j);
        if (x >= w || y >= h) continue;
        frame.cast[(h - 1 - y) * w + x] = float(texel(i, j) / 32767.0);
      }
    vtkNew<vtkWindowToImageFilter> grab;
    grab->SetInput(window);
    grab->SetInputBufferTypeToRGB();
    grab->ReadFrontBufferOff();
    grab->ShouldRerenderOff();
    grab->Update();
    auto* rgb = vtkUnsignedCharArray::SafeDownCast(grab->GetOutput()->GetPointData()->GetScalars());
    for (std::size_t y = 0; y < h; ++y)
      for (std::size_t x = 0; x < w; ++x)
        frame.displayed[(h - 1 - y) * w + x] =
            float(rgb->GetTypedComponent(vtkIdType(y * w + x), 0) / 255.0);
    // The display model: the quad covers pixels [origin, origin + N) and its texture
    // coordinates run from texel centre 0 to texel centre N−1, so pixel centre X + 0.5 reads
    // texel position (X + 0.5 − origin)·(N − 1)/N, bilinearly; the unsigned-short texture is
    // normalised by 65535 and scaled by the helper's pixel scale 2, then stored in 8 bits.
    for (const bool stretched : {true, false}) {
      const auto position = [&](std::size_t pixel, int a) {
        const double p = double(pixel) + 0.5 - origin[a];
        return stretched ? p * (in_use[a] - 1) / in_use[a] : p - 0.5;
      };
      int worst = 0;
      for (std::size_t y = 0; y < h; ++y)
        for (std::size_t x = 0; x < w; ++x) {
          double v = 0;
          const double u = double(x) - origin[0], t = double(y) - origin[1];
          if (u >= 0 && u < in_use[0] && t >= 0 && t < in_use[1]) {
            const double sx = std::clamp(position(x, 0), 0.0, in_use[0] - 1.0);
            const double sy = std::clamp(position(y, 1), 0.0, in_use[1] - 1.0);
            const int i0 = int(sx), j0 = int(sy);
            const int i1 = std::min(i0 + 1, in_use[0] - 1), j1 = std::min(j0 + 1, in_use[1] - 1);
            const double fx = sx - i0, fy = sy - j0;
            v = (1 - fy) * ((1 - fx) * texel(i0, j0) + fx * texel(i1, j0)) +
                fy * ((1 - fx) * texel(i0, j1) + fx * texel(i1, j1));
            v *= 2.0 / 65535;
          }
          const int predicted = int(std::lround(std::min(v, 1.0) * 255));
          const int seen = int(rgb->GetTypedComponent(vtkIdType(y * w + x), 0));
          worst = std::max(worst, std::abs(predicted - seen));
        }
      (stretched ? frame.display_model_steps : frame.identity_model_steps) = worst;
    }
    frame.wrong_blocks = wrongly_empty_blocks();
    return frame;
  }
};

// variant "shaded": the phantom as it is (ε/σ varies: bone shading, tissue 0.2), where VTK's
// interpolation of ε/σ differs from the model at the steep bone edges; "albedo": the same σ
// with ε = σ (constant ε/σ = 1), where VTK's classification reproduces the model exactly (up
// to its 15-bit tables and fixed-point compositing), so the comparison is about sampling and
// arithmetic alone.
int speed(const fs::path& out, int n, int w, const std::string& variant) {
  RectVolume volume = echo4d::recon::ct_phantom({n, n, n});
  if (variant == "albedo") volume.emission_values() = volume.sigma_values();
  const Camera camera = Camera::framing(volume.bounds(), 1.0);
  std::printf("speed %s: %d^3 at %dx%d, %d threads\n", variant.c_str(), n, w, w,
              omp_get_max_threads());
  const echo4d::methods::Scene scene(volume);
  const Registered cp_method = registered(scene, "cp");
  // Reference certified to 0.05 grey level (relative 0.0002).
  const CpRun reference = render_cp_relative(cp_method, camera, w, w, 0.0002);
  const auto& ref = reference.image.layer("estimate");
  const double brightest = echo4d::render::brightest(reference.image);
  std::printf("speed: reference %.1f s, widest %.3g grey\n", reference.seconds,
              255 * reference.stats.widest_error / brightest);
  std::string json =
      "{\n  \"variant\": \"" + variant + "\", \"volume\": \"ct_phantom " + std::to_string(n) +
      "^3\", \"width\": " + std::to_string(w) + ", \"height\": " + std::to_string(w) +
      ", \"threads\": " + std::to_string(omp_get_max_threads()) +
      ", \"brightest\": " + num(brightest) +
      ",\n  \"reference\": {\"rel_tol\": 0.0002, \"seconds\": " + num(reference.seconds) +
      ", \"widest_error_grey\": " + num(255 * reference.stats.widest_error / brightest) +
      "},\n  \"runs\": [";
  bool first = true;
  const auto add = [&](const std::string& method, const std::string& parameter, double value,
                       double t, const std::vector<float>& image, const std::string& extra) {
    const GreyError e = grey_error(image, ref, brightest);
    json += std::string(first ? "\n    " : ",\n    ") + "{\"method\": \"" + method + "\", \"" +
            parameter + "\": " + num(value) + ", \"seconds\": " + num(t) + ", " + error_json(e) +
            extra + "}";
    first = false;
    std::printf("speed: %s %s %g: %.2f s, max %.2f p99 %.2f grey\n", method.c_str(),
                parameter.c_str(), value, t, e.max, e.p99);
    std::fflush(stdout);
  };
  // pc as echo4d renders it (exact empty-space skipping), the full march every step samples
  // (pc_full: the textbook baseline), and pc with early ray termination at transparency 1e-3
  // (pc_cutoff: what VTK's caster also does; it only lowers the intensity, at most by
  // 1e-3·ε_max·(path left) per ray).
  // The occupancy grid is built once per volume, as VTK builds its space-leaping table in the
  // first Render(), which is not timed either; its build time is reported.
  const auto occupancy_start = std::chrono::steady_clock::now();
  const echo4d::recon::RectOccupancy occupancy(volume, echo4d::recon::kPcSkipBlock);
  const double occupancy_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - occupancy_start).count();
  std::printf("speed: pc occupancy grid built in %.3f s (%.0f%% of its blocks clear)\n",
              occupancy_seconds, 100 * occupancy.clear_fraction());
  // Steps between the powers of two too (1.5, 0.75; 1.25 with early termination): a user picks
  // the coarsest step that is accurate enough, and VTK's errors fall between the doublings.
  for (double step : {2.0, 1.5, 1.0, 0.75, 0.5, 0.25, 0.1}) {
    // The registry's pc: its own occupancy grid (the same kPcSkipBlock), prepared untimed.
    const Registered method = registered(scene, "pc", step);
    Image pc;
    const double t = best_of_two([&] { pc = render_pc(method, camera, w, w); });
    add("pc", "step", step, t, pc.layer("estimate"),
        ", \"occupancy_seconds\": " + num(occupancy_seconds));
    if (step == 0.5)
      echo4d::render::write_png(out / ("speed_" + variant + "_pc_0.5.png"), pc, "estimate",
                                brightest);
  }
  {
    // Bypasses the registry: skip_empty = false is not a knob of its pc.
    PcOptions full{0.5};
    full.skip_empty = false;
    Image pc;
    const double t =
        best_of_two([&] { pc = echo4d::recon::render_pc(volume, camera, w, w, full); });
    add("pc_full", "step", 0.5, t, pc.layer("estimate"), "");
  }
  for (double step : {2.0, 1.5, 1.25, 1.0, 0.75, 0.5}) {
    // Bypasses the registry: early termination (PcOptions::cutoff) is not a knob of its pc.
    PcOptions cut{step};
    cut.cutoff = 1e-3;
    Image pc;
    const double t = best_of_two(
        [&] { pc = echo4d::recon::render_pc(volume, camera, w, w, cut, {}, &occupancy); });
    add("pc_cutoff", "step", step, t, pc.layer("estimate"),
        ", \"occupancy_seconds\": " + num(occupancy_seconds));
  }
  for (double relative : {0.02, 0.004, 0.002}) {
    const CpRun cp = render_cp_relative(cp_method, camera, w, w, relative);
    add("cp", "rel_tol", relative, cp.seconds, cp.image.layer("estimate"),
        ", \"certified_half_width_grey\": " + num(127.5 * cp.stats.widest_error / brightest));
    if (relative == 0.002)
      echo4d::render::write_png(out / ("speed_" + variant + "_cp_0.002.png"), cp.image, "estimate",
                                brightest);
  }
  VtkScene vtk(volume, camera, w, w);
  for (double d : {1.0, 0.5, 0.25, 0.1}) {
    double t = 0;
    const VtkScene::Frame frame = vtk.render(d, &t);
    // The error of the mapper's own image; the frame buffer's only as extra fields (see
    // VtkScene: VTK's display step resamples the image).
    const GreyError displayed = grey_error(frame.displayed, ref, brightest);
    add("vtk", "sample_distance", d, t, frame.cast,
        ", \"displayed_max_grey\": " + num(displayed.max) +
            ", \"displayed_p99_grey\": " + num(displayed.p99) +
            ", \"display_model_steps\": " + std::to_string(frame.display_model_steps) +
            ", \"identity_model_steps\": " + std::to_string(frame.identity_model_steps) +
            ", \"wrongly_empty_blocks\": " + std::to_string(frame.wrong_blocks));
    std::printf(
        "speed: vtk %g displayed: max %.2f p99 %.2f grey; display model off by %d (one "
        "texel per pixel: %d) 8-bit steps; %ld wrongly empty blocks\n",
        d, displayed.max, displayed.p99, frame.display_model_steps, frame.identity_model_steps,
        frame.wrong_blocks);
    if (d == 0.5) {
      for (const bool cast : {true, false}) {
        Image image(w, w);
        image.add_layer("estimate") = cast ? frame.cast : frame.displayed;
        echo4d::render::write_png(
            out / ("speed_" + variant + (cast ? "_vtk_0.5.png" : "_vtk_0.5_displayed.png")), image,
            "estimate", brightest);
      }
    }
  }
  json += "\n  ]";
  {
    // The space-leaping table built in pieces, one per thread, at d = 0.5: what the fix changes.
    VtkScene pieces(volume, camera, w, w, false);
    double t = 0;
    const VtkScene::Frame frame = pieces.render(0.5, &t);
    const GreyError cast = grey_error(frame.cast, ref, brightest);
    const GreyError displayed = grey_error(frame.displayed, ref, brightest);
    json += ",\n  \"vtk_multi_piece_space_leaping\": {\"sample_distance\": 0.5, " +
            error_json(cast) + ", \"displayed_max_grey\": " + num(displayed.max) +
            ", \"displayed_p99_grey\": " + num(displayed.p99) +
            ", \"wrongly_empty_blocks\": " + std::to_string(frame.wrong_blocks) +
            ", \"blocks_with_matter\": " + std::to_string(pieces.blocks_with_matter()) + "}";
    std::printf(
        "speed: vtk 0.5 with multi-piece space leaping: max %.2f p99 %.2f grey "
        "(displayed: max %.2f p99 %.2f), %ld of %ld blocks with matter flagged empty\n",
        cast.max, cast.p99, displayed.max, displayed.p99, frame.wrong_blocks,
        pieces.blocks_with_matter());
  }
  json += "\n}\n";
  echo4d::write_text_atomically(out / ("speed_" + variant + ".json"), json);
  return 0;
}

// Checks the VTK set-up against the closed form: a constant σ, ε = σ/2 cube (64³), the centre
// pixel's ray crosses 63 units along −z, so I = (ε/σ)(1 − e^{−63σ}) exactly.
int vtk_check(const fs::path& out) {
  std::string json =
      "{\"volume\": \"constant 64^3, emission = sigma/2\", \"sample_distance\": "
      "0.5, \"cases\": [";
  for (double sigma : {0.001, 0.01, 0.05, 0.2}) {
    const RectVolume volume = echo4d::recon::constant_volume(
        {64, 64, 64}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), sigma, 0.5 * sigma);
    const Camera camera = Camera::framing(volume.bounds(), 1.0);
    VtkScene vtk(volume, camera, 64, 64);
    double t = 0;
    const VtkScene::Frame frame = vtk.render(0.5, &t);
    const double value = frame.cast[32 * 64 + 32], shown = frame.displayed[32 * 64 + 32];
    const double exact = 0.5 * (1 - std::exp(-sigma * 63));
    json += std::string(sigma == 0.001 ? "" : ", ") + "{\"sigma\": " + num(sigma) +
            ", \"vtk\": " + num(value) + ", \"vtk_displayed\": " + num(shown) +
            ", \"exact\": " + num(exact) + "}";
    std::printf("vtk_check: sigma %g: vtk %.6f (displayed %.6f) exact %.6f\n", sigma, value, shown,
                exact);
  }
  echo4d::write_text_atomically(out / "vtk_check.json", json + "]}\n");
  return 0;
}

}  // namespace

// CPU seconds of the whole process (all threads): on a shared machine less disturbed by other
// jobs than wall time, which also counts the time this process waits for a core.
double cpu_seconds(const std::function<void()>& work) {
  const auto now = [] {
    timespec t{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
  };
  const double start = now();
  work();
  return now() - start;
}

int cp_ratio(const fs::path& out, int n, int w, const std::string& variant) {
  RectVolume volume = echo4d::recon::ct_phantom({n, n, n});
  if (variant == "albedo") volume.emission_values() = volume.sigma_values();
  const Camera camera = Camera::framing(volume.bounds(), 1.0);
  const echo4d::methods::Scene scene(volume);
  const Registered pc_method = registered(scene, "pc", 0.5), cp_method = registered(scene, "cp");
  Image pc;
  const auto pc_run = [&] { pc = render_pc(pc_method, camera, w, w); };
  const double pc_seconds = best_of_two(pc_run);
  const double pc_cpu = std::min(cpu_seconds(pc_run), cpu_seconds(pc_run));
  // The full march too (no empty-space skipping): the textbook baseline. Bypasses the registry:
  // skip_empty = false is not a knob of its pc.
  PcOptions full{0.5};
  full.skip_empty = false;
  const auto pc_full_run = [&] { pc = echo4d::recon::render_pc(volume, camera, w, w, full); };
  const double pc_full_cpu = std::min(cpu_seconds(pc_full_run), cpu_seconds(pc_full_run));
  const CpRun cp = render_cp_relative(cp_method, camera, w, w, 0.002);
  const auto cp_run = [&] { render_cp_relative(cp_method, camera, w, w, 0.002); };
  const double cp_cpu = cpu_seconds(cp_run) / 2;  // render_cp_relative runs twice (best of two)
  std::printf(
      "cp_ratio %s %d^3 %dx%d, %d threads: pc 0.5 %.3f s (cpu %.3f), cp rel 0.002 %.3f s "
      "(cpu %.3f; %ld quadratures, %ld segments, %ld unmet), ratio wall %.2f cpu %.2f; full "
      "march pc cpu %.3f, ratio cpu %.2f\n",
      variant.c_str(), n, w, w, omp_get_max_threads(), pc_seconds, pc_cpu, cp.seconds, cp_cpu,
      cp.stats.quadratures, cp.stats.segments, cp.stats.unmet_pixels, cp.seconds / pc_seconds,
      cp_cpu / pc_cpu, pc_full_cpu, cp_cpu / pc_full_cpu);
  // One line per run, appended: scripts/results/raycast.sh repeats the run and reports medians.
  std::FILE* f = std::fopen((out / "cp_ratio.jsonl").c_str(), "a");
  if (!f) return 1;
  std::fprintf(f,
               "{\"variant\": \"%s\", \"n\": %d, \"width\": %d, \"threads\": %d, "
               "\"pc_seconds\": %.6g, \"cp_seconds\": %.6g, \"pc_cpu\": %.6g, \"cp_cpu\": %.6g, "
               "\"pc_full_cpu\": %.6g, "
               "\"quadratures\": %ld, \"segments\": %ld, \"unmet\": %ld}\n",
               variant.c_str(), n, w, omp_get_max_threads(), pc_seconds, cp.seconds, pc_cpu, cp_cpu,
               pc_full_cpu, cp.stats.quadratures, cp.stats.segments, cp.stats.unmet_pixels);
  std::fclose(f);
  return 0;
}

// ---------------------------------------------------------------------------------------------
// cast_pc as it was before the lean walk and sampler (the general RectTraversal on the coarse
// grid, RectVolume::sample_grid per step), to time the two side by side in one run.
echo4d::render::PcResult bench_legacy_cast_pc(const RectVolume& volume, const Ray& ray,
                                              const PcOptions& options,
                                              const echo4d::recon::RectOccupancy& occupancy) {
  using namespace echo4d::recon;
  const BoxClip clip = clip_to_volume_uncertified(volume, ray);
  if (!clip.hit) return echo4d::render::PcResult{};
  const Eigen::Vector3d grid_origin = volume.to_grid(ray.origin);
  const Eigen::Vector3d grid_direction =
      (ray.direction.array() / volume.spacing().array()).matrix();
  const auto sample_at = [&](double t, double& sigma, double& emission) {
    const auto sample = volume.sample_grid(grid_origin + t * grid_direction);
    sigma = sample.sigma;
    emission = sample.emission;
  };
  echo4d::render::StepMarch march(clip.t_enter, clip.t_exit, options.step, options.cutoff,
                                  sample_at);
  double covered = clip.t_enter;
  traverse(occupancy.grid(), ray, [&](const CellSegment& segment) {
    if (segment.t_enter > clip.t_exit) return false;
    if (segment.t_enter > covered) march.march_span(covered, segment.t_enter);
    covered = std::max(covered, segment.t_exit);
    if (!occupancy.clear(segment.cell)) march.march_span(segment.t_enter, segment.t_exit);
    return !march.stopped();
  });
  if (covered < clip.t_exit) march.march_span(covered, clip.t_exit);
  return march.result();
}

// Bypasses the registry: times render_pc beside the per-ray legacy copy with the same PcOptions,
// cutoff included (not a knob of the registry's pc).
int pc_quick(int n, int w, const std::string& variant, int repeats) {
  RectVolume volume = echo4d::recon::ct_phantom({n, n, n});
  if (variant == "albedo") volume.emission_values() = volume.sigma_values();
  const Camera camera = Camera::framing(volume.bounds(), 1.0);
  const echo4d::recon::RectOccupancy occupancy(volume, echo4d::recon::kPcSkipBlock);
  std::printf("pc_quick %s %d^3 at %dx%d, %d threads, %d repeats (median CPU s / wall s)\n",
              variant.c_str(), n, w, w, omp_get_max_threads(), repeats);
  const auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  for (const double cutoff : {0.0, 1e-3}) {
    for (const double step : {2.0, 1.5, 1.0, 0.75, 0.5}) {
      PcOptions options{step};
      options.cutoff = cutoff;
      Image current, legacy(w, w);
      auto& legacy_estimate = legacy.add_layer("estimate");
      const auto run_current = [&] {
        current = echo4d::recon::render_pc(volume, camera, w, w, options, {}, &occupancy);
      };
      const auto run_legacy = [&] {
        echo4d::render::for_each_pixel(w, w, {}, [&](int x, int y) {
          legacy_estimate[legacy.index(x, y)] = static_cast<float>(
              bench_legacy_cast_pc(volume, camera.pixel_ray(x, y, w, w), options, occupancy)
                  .intensity);
        });
      };
      std::vector<double> cpu_new, cpu_old, wall_new, wall_old;
      for (int r = 0; r < repeats; ++r) {
        wall_old.push_back(seconds([&] { cpu_old.push_back(cpu_seconds(run_legacy)); }));
        wall_new.push_back(seconds([&] { cpu_new.push_back(cpu_seconds(run_current)); }));
      }
      const bool same = current.layer("estimate") == legacy_estimate;
      std::printf(
          "pc_quick: step %-4g cutoff %-5g  legacy %.3f / %.3f  now %.3f / %.3f  ratio cpu %.2f "
          "wall %.2f  %s\n",
          step, cutoff, median(cpu_old), median(wall_old), median(cpu_new), median(wall_new),
          median(cpu_old) / median(cpu_new), median(wall_old) / median(wall_new),
          same ? "same image" : "IMAGES DIFFER");
      std::fflush(stdout);
      if (!same) return 1;
    }
  }
  return 0;
}

// Bypasses the registry: pc with early termination (PcOptions::cutoff, not a registry knob)
// beside the per-ray legacy copy.
int pc_vs_vtk(const fs::path& out, int n, int w, const std::string& variant, int repeats) {
  RectVolume volume = echo4d::recon::ct_phantom({n, n, n});
  if (variant == "albedo") volume.emission_values() = volume.sigma_values();
  const Camera camera = Camera::framing(volume.bounds(), 1.0);
  const echo4d::recon::RectOccupancy occupancy(volume, echo4d::recon::kPcSkipBlock);
  VtkScene vtk(volume, camera, w, w);
  std::printf("pc_vs_vtk %s %d^3 at %dx%d, %d threads, %d repeats (median wall s)\n",
              variant.c_str(), n, w, w, omp_get_max_threads(), repeats);
  const auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  for (const auto& [d, step] : {std::pair{1.0, 2.0}, std::pair{0.5, 1.0}}) {
    PcOptions options{step};
    options.cutoff = 1e-3;
    vtk.mapper->SetSampleDistance(static_cast<float>(d));
    vtk.window->Render();  // warm-up, as in VtkScene::render
    std::vector<double> t_vtk, t_old, t_new;
    for (int r = 0; r < repeats; ++r) {
      t_vtk.push_back(seconds([&] { vtk.window->Render(); }));
      t_old.push_back(seconds([&] {
        echo4d::render::for_each_pixel(w, w, {}, [&](int x, int y) {
          bench_legacy_cast_pc(volume, camera.pixel_ray(x, y, w, w), options, occupancy);
        });
      }));
      t_new.push_back(seconds(
          [&] { echo4d::recon::render_pc(volume, camera, w, w, options, {}, &occupancy); }));
    }
    std::printf(
        "pc_vs_vtk: vtk d %g %.3f s | pc_cutoff step %g: earlier %.3f s (vtk/earlier %.2f), now "
        "%.3f s (vtk/now %.2f)\n",
        d, median(t_vtk), step, median(t_old), median(t_vtk) / median(t_old), median(t_new),
        median(t_vtk) / median(t_new));
    std::fflush(stdout);
    std::FILE* f = std::fopen((out / "pc_vs_vtk.jsonl").c_str(), "a");
    if (!f) return 1;
    std::fprintf(f,
                 "{\"variant\": \"%s\", \"n\": %d, \"width\": %d, \"threads\": %d, "
                 "\"repeats\": %d, \"sample_distance\": %g, \"method\": \"pc_cutoff\", "
                 "\"step\": %g, \"vtk_seconds\": %.6g, \"pc_seconds\": %.6g}\n",
                 variant.c_str(), n, w, omp_get_max_threads(), repeats, d, step, median(t_vtk),
                 median(t_new));
    std::fclose(f);
  }
  return 0;
}

// Bypasses the registry: pc with a cutoff (not a registry knob), a bare target for perf.
int pc_profile(int n, int w, const std::string& variant, double step, double cutoff, int repeats) {
  RectVolume volume = echo4d::recon::ct_phantom({n, n, n});
  if (variant == "albedo") volume.emission_values() = volume.sigma_values();
  const Camera camera = Camera::framing(volume.bounds(), 1.0);
  const echo4d::recon::RectOccupancy occupancy(volume, echo4d::recon::kPcSkipBlock);
  PcOptions options{step};
  options.cutoff = cutoff;
  std::vector<double> cpu;
  for (int r = 0; r < repeats; ++r)
    cpu.push_back(cpu_seconds(
        [&] { echo4d::recon::render_pc(volume, camera, w, w, options, {}, &occupancy); }));
  std::sort(cpu.begin(), cpu.end());
  std::printf("pc_profile %s step %g cutoff %g: median CPU %.3f s per image (%d images)\n",
              variant.c_str(), step, cutoff, cpu[cpu.size() / 2], repeats);
  return 0;
}

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: raycast_bench fig4_13|convergence|speed OUTDIR [args]\n");
    return 2;
  }
  const std::string mode = argv[1];
  const fs::path out = argv[2];
  fs::create_directories(out);
  const auto arg = [&](int i, int fallback) { return argc > i ? std::atoi(argv[i]) : fallback; };
  if (mode == "fig4_13") return fig4_13(out, arg(3, 384), arg(4, 224));
  if (mode == "convergence") return convergence(out);
  if (mode == "speed") return speed(out, arg(3, 256), arg(4, 512), argc > 5 ? argv[5] : "shaded");
  if (mode == "vtk_check") return vtk_check(out);
  if (mode == "pc_quick")
    return pc_quick(arg(3, 256), arg(4, 512), argc > 5 ? argv[5] : "albedo", arg(6, 3));
  if (mode == "pc_vs_vtk")
    return pc_vs_vtk(out, arg(3, 256), arg(4, 512), argc > 5 ? argv[5] : "albedo", arg(6, 5));
  if (mode == "pc_profile" && argc > 8)
    return pc_profile(arg(3, 256), arg(4, 512), argv[5], std::atof(argv[6]), std::atof(argv[7]),
                      arg(8, 5));
  if (mode == "cp_ratio")
    return cp_ratio(out, arg(3, 256), arg(4, 512), argc > 5 ? argv[5] : "shaded");
  std::fprintf(stderr, "raycast_bench: unknown mode %s\n", mode.c_str());
  return 2;
}
