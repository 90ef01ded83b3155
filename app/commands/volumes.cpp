// echo4d volumes: the left-ventricular cavity volume of every phase of a study, its end-diastolic
// and end-systolic volumes and the ejection fraction (recon/measure/cavity.h; docs/formats.md
// "Cavity volumes").
//
//   echo4d volumes --study S [--level L] [--seed x,y,z] --out volumes.csv|volumes.json
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QStringList>
#include <cstdio>
#include <string>
#include <vector>

#include "acquisition/study.h"
#include "app/cli/command_line.h"
#include "app/cli/commands.h"
#include "app/commands/json_lines.h"
#include "recon/measure/cavity.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::cli {

namespace {

struct PhaseVolume {
  int phase = 0;
  measure::CavityMeasure cavity;
};

std::string csv_text(const std::vector<PhaseVolume>& phases, const measure::EjectionFraction& e) {
  std::string out = "phase,volume_ml,samples,no_data_border_samples,no_data_border_ml\n";
  for (const PhaseVolume& p : phases)
    out += std::to_string(p.phase) + "," + json_number(p.cavity.volume_ml) + "," +
           std::to_string(p.cavity.samples) + "," + std::to_string(p.cavity.no_data_border) + "," +
           json_number(p.cavity.no_data_border_ml) + "\n";
  out += "EDV," + json_number(e.edv_ml) + "\n";
  out += "ESV," + json_number(e.esv_ml) + "\n";
  out += "EF," + json_number(e.ef) + "\n";
  return out;
}

std::string json_text_of(const std::vector<PhaseVolume>& phases, const measure::EjectionFraction& e,
                         double level, const Eigen::Vector3d& seed) {
  QJsonArray rows;
  for (const PhaseVolume& p : phases)
    rows.append(
        QJsonObject{{"phase", p.phase},
                    {"volume_ml", p.cavity.volume_ml},
                    {"samples", static_cast<double>(p.cavity.samples)},
                    {"no_data_border_samples", static_cast<double>(p.cavity.no_data_border)},
                    {"no_data_border_ml", p.cavity.no_data_border_ml}});
  const QJsonObject root{{"format", "echo4d-volumes"},
                         {"version", 1},
                         {"level", level},
                         {"seed_mm", QJsonArray{seed.x(), seed.y(), seed.z()}},
                         {"phases", rows},
                         {"edv_ml", e.edv_ml},
                         {"esv_ml", e.esv_ml},
                         {"ed_phase", e.ed_phase},
                         {"es_phase", e.es_phase},
                         {"ef", e.ef}};
  return QJsonDocument(root).toJson(QJsonDocument::Indented).toStdString();
}

}  // namespace

int run_volumes(const QStringList& args) {
  CommandLine cl("volumes",
                 "the cavity volume (mL) of every phase of a study, EDV, ESV and the ejection "
                 "fraction");
  cl.option("study", "the study folder written by 'echo4d sort'", "STUDY_DIR");
  char default_level[32];
  std::snprintf(default_level, sizeof default_level, "%g", measure::kDefaultCavityLevel);
  cl.option("level",
            "echo level on the study's 0..1 intensity scale: the cavity is the connected region "
            "below it; the default lies between blood and the tissue around the ventricle (the "
            "classification's 0.35 would take that tissue in too)",
            "L", default_level);
  cl.option("seed",
            "a point inside the cavity, in mm in the study's frame (x = r cos phi, y = depth, "
            "z = r sin phi); default on the probe axis at mid-depth",
            "x,y,z");
  cl.option("out", "the table to write: .csv or .json (by the name's extension)", "FILE");
  if (!cl.parse(args)) return 0;
  const double level = cl.number("level");
  if (!(level > 0 && level <= 1)) throw UsageError("--level must be in (0, 1]");
  const std::filesystem::path out = cl.required_text("out");
  const std::string extension = out.extension().string();
  if (extension != ".csv" && extension != ".json")
    throw UsageError("--out " + out.string() + ": the name must end in .csv or .json");
  const std::filesystem::path study_dir = cl.required_text("study");
  check_output_apart(out, std::vector<std::filesystem::path>{study_dir});
  const acquisition::Study study = acquisition::read_study(study_dir);
  Eigen::Vector3d seed = measure::default_seed_mm(study.record.grid);
  if (cl.has("seed")) {
    const std::array<double, 3> s = cl.vec3("seed");
    seed = Eigen::Vector3d(s[0], s[1], s[2]);
  }

  std::vector<PhaseVolume> phases;
  std::vector<double> volumes;
  Progress progress("volumes", study.record.phases.size());
  for (int k = 0; k < static_cast<int>(study.record.phases.size()); ++k) {
    const grid::CylindricalNrrd phase = acquisition::load_phase(study, k);
    try {
      phases.push_back({k, measure::measure_cavity(phase.volume, 0, level, seed)});
    } catch (const InputError& e) {
      throw InputError(study_dir.string() + " phase " + std::to_string(k) + ": " + e.what());
    }
    volumes.push_back(phases.back().cavity.volume_ml);
    progress.advance();
  }
  progress.finish();
  const measure::EjectionFraction e = measure::ejection_fraction(volumes);
  write_text_atomically(
      out, extension == ".csv" ? csv_text(phases, e) : json_text_of(phases, e, level, seed));
  std::printf(
      "echo4d volumes: %zu phases; EDV %.1f mL (phase %d), ESV %.1f mL (phase %d), "
      "EF %.1f%% -> %s\n",
      phases.size(), e.edv_ml, e.ed_phase, e.esv_ml, e.es_phase, 100 * e.ef, out.c_str());
  return 0;
}

}  // namespace echo4d::cli
