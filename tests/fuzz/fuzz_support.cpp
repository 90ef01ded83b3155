#include "tests/fuzz/fuzz_support.h"

#include <unistd.h>

#include <QStringList>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <system_error>

#include "app/cli/commands.h"
#include "recon/grid/cylindrical.h"
#include "recon/grid/nrrd_io.h"
#include "recon/grid/rect_volume.h"

namespace echo4d::fuzz {

namespace fs = std::filesystem;

namespace {

struct Scratch {
  fs::path path;
  Scratch() {
    path = fs::temp_directory_path() / ("echo4d_fuzz_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~Scratch() {
    std::error_code ignored;
    fs::remove_all(path, ignored);
  }
};

}  // namespace

const fs::path& scratch_dir() {
  static const Scratch scratch;
  return scratch.path;
}

fs::path write_input(const std::string& name, const std::uint8_t* data, std::size_t size) {
  const fs::path path = scratch_dir() / name;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  out.close();
  if (!out) {
    std::fprintf(stderr, "fuzz: cannot write %s\n", path.c_str());
    std::abort();
  }
  return path;
}

namespace {

// Runs an echo4d subcommand in this process; a failure here is a broken fixture, not a finding.
void run_or_abort(int (*run)(const QStringList&), const QStringList& args) {
  int status = 1;
  try {
    status = run(args);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz fixture: echo4d %s: %s\n", args.join(' ').toUtf8().constData(),
                 e.what());
  }
  if (status != 0) std::abort();
}

}  // namespace

const fs::path& valid_study() {
  static const fs::path study = [] {
    ::setenv("ECHO4D_NO_PROGRESS", "1", 1);
    const fs::path acquisition = scratch_dir() / "acquisition";
    const fs::path out = scratch_dir() / "valid_study";
    const auto q = [](const fs::path& p) { return QString::fromStdString(p.string()); };
    run_or_abort(cli::run_phantom, {"phantom", "--out", q(acquisition), "--size", "32", "--angles",
                                    "6", "--phases", "2", "--seed", "1"});
    run_or_abort(cli::run_sort, {"sort", "--manifest", q(acquisition / "manifest.csv"), "--probe",
                                 q(acquisition / "probe.json"), "--out", q(out)});
    return out;
  }();
  return study;
}

const RayVolumes& ray_volumes() {
  static const RayVolumes volumes = [] {
    RayVolumes v;
    // Rectilinear: smooth σ and ε with σ = 0 in one corner and one dense cell, so rays meet
    // transparent, ordinary and nearly opaque cells.
    grid::RectVolume rect({6, 5, 4}, Eigen::Vector3d(-1.0, -2.0, 0.5),
                          Eigen::Vector3d(0.5, 1.0, 0.75));
    for (int k = 0; k < 4; ++k)
      for (int j = 0; j < 5; ++j)
        for (int i = 0; i < 6; ++i) {
          const double sigma = (i + j + k < 2) ? 0.0 : 0.2 * (i + 1) + 0.1 * j * k;
          rect.set(i, j, k, (i == 3 && j == 2 && k == 1) ? 80.0 : sigma, 0.5 + 0.25 * (i ^ j ^ k));
        }
    v.rectilinear = scratch_dir() / "volume.vti";
    grid::write_vti(v.rectilinear, rect);
    // Cylindrical: the r = 0 samples equal for every k (the grid's contract), one not-data
    // sector.
    grid::CylindricalGrid g;
    g.nr = 5, g.ny = 4, g.nphi = 6, g.dr = 1.0, g.y0 = -1.0, g.dy = 0.5, g.phi0 = 0.1;
    grid::CylindricalVolume cyl(g, {"absorption", "emission"});
    for (int k = 0; k < g.nphi; ++k)
      for (int j = 0; j < g.ny; ++j)
        for (int i = 0; i < g.nr; ++i) {
          const int kk = i == 0 ? 0 : k;
          cyl.at(0, i, j, k) = static_cast<float>(0.3 * (i + 1) + 0.2 * ((j + kk) % 3));
          cyl.at(1, i, j, k) = static_cast<float>(1.0 + 0.5 * ((i * kk + j) % 4));
          cyl.coverage()[g.index(i, j, k)] = (k == 4 && i > 0) ? grid::kNotData : grid::kMeasured;
        }
    v.cylindrical = scratch_dir() / "cyl.nrrd";
    grid::write_nrrd_fields(v.cylindrical, cyl, 0, grid::NrrdEncoding::raw);
    grid::write_nrrd_coverage(scratch_dir() / "cyl_coverage.nrrd", cyl, 0, grid::NrrdEncoding::raw);
    return v;
  }();
  return volumes;
}

void silence_stdout() {
  if (std::getenv("ECHO4D_FUZZ_SHOW_OUTPUT")) return;  // for a look at what the commands answer
  if (!std::freopen("/dev/null", "w", stdout)) std::abort();
}

void report_unexpected(std::string_view target, const char* what) {
  std::fprintf(stderr, "fuzz %.*s: not a refusal (InputError) but: %s\n",
               static_cast<int>(target.size()), target.data(), what);
  std::abort();
}

}  // namespace echo4d::fuzz
