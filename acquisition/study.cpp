#include "acquisition/study.h"

#include <sys/stat.h>

#include <QByteArray>
#include <QCryptographicHash>
#include <QFile>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QJsonParseError>
#include <QString>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <numbers>

#include "render/util/atomic_file.h"
#include "render/util/error.h"

namespace echo4d::acquisition {
namespace fs = std::filesystem;

namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;

QString q(const std::string& s) {
  return QString::fromStdString(s);
}

QJsonArray string_array(const std::vector<std::string>& v) {
  QJsonArray a;
  for (const auto& s : v) a.append(q(s));
  return a;
}

QJsonObject grid_json(const grid::CylindricalGrid& g) {
  QJsonObject o;
  o["type"] = "cylindrical";
  o["nr"] = g.nr;
  o["ny"] = g.ny;
  o["nphi"] = g.nphi;
  o["dr_mm"] = g.dr;
  o["y0_mm"] = g.y0;
  o["dy_mm"] = g.dy;
  o["phi0_deg"] = g.phi0 * kDegPerRad;
  o["dphi_deg"] = 360.0 / g.nphi;
  return o;
}

QJsonObject frame_json(const FrameProvenance& f) {
  QJsonObject o;
  o["line"] = f.line;
  o["file"] = q(f.file);
  if (f.frame) o["frame"] = *f.frame;
  o["angle_deg"] = f.angle_deg;
  if (f.manifest_phase) o["manifest_phase"] = *f.manifest_phase;
  if (f.time_s) o["time_s"] = *f.time_s;
  if (!f.extra.empty()) {
    QJsonObject extra;
    for (const auto& [k, v] : f.extra) extra[q(k)] = q(v);
    o["extra"] = extra;
  }
  if (f.phase >= 0) o["phase"] = f.phase;
  if (f.angle_slot >= 0) o["angle_slot"] = f.angle_slot;
  o["status"] = q(f.status);
  if (!f.reason.empty()) o["reason"] = q(f.reason);
  return o;
}

QJsonObject qc_json(const QcReport& qc) {
  QJsonObject o;
  o["frames_listed"] = qc.frames_listed;
  o["frames_read"] = qc.frames_read;
  o["frames_used"] = qc.frames_used;
  QJsonArray rejected;
  for (const auto& f : qc.rejected) rejected.append(frame_json(f));
  o["rejected"] = rejected;
  QJsonArray dups;
  for (const auto& d : qc.duplicates) {
    QJsonObject e;
    e["angle_slot"] = d.angle_slot;
    e["angle_deg"] = d.angle_deg;
    e["phase"] = d.phase;
    QJsonArray lines;
    for (int l : d.lines) lines.append(l);
    e["lines"] = lines;
    dups.append(e);
  }
  o["duplicates"] = dups;
  o["duplicate_policy"] = q(qc.duplicate_policy);
  QJsonArray gaps;
  for (const auto& g : qc.gaps) {
    QJsonObject e;
    e["angle_slot"] = g.angle_slot;
    e["angle_deg"] = g.angle_deg;
    e["phase"] = g.phase;
    e["cause"] = q(g.cause);
    e["filled"] = g.filled;
    gaps.append(e);
  }
  o["gaps"] = gaps;
  QJsonArray beats;
  for (const auto& b : qc.rejected_beats) {
    QJsonObject e;
    e["index"] = b.index;
    e["start_s"] = b.start_s;
    e["rr_s"] = b.rr_s;
    e["frames"] = b.frames;
    beats.append(e);
  }
  o["rejected_beats"] = beats;
  if (qc.median_rr_s) o["median_rr_s"] = *qc.median_rr_s;
  QJsonObject angles;
  angles["angle_count"] = qc.angles.angle_count;
  angles["spacing_deg"] = qc.angles.spacing_deg;
  angles["phi0_deg"] = qc.angles.phi0_deg;
  angles["max_irregularity"] = qc.angles.max_irregularity;
  angles["resampled"] = qc.angles.resampled;
  o["angles"] = angles;
  o["warnings"] = string_array(qc.warnings);
  o["notes"] = string_array(qc.notes);
  return o;
}

// ---- reading ----

class JsonFields {
 public:
  explicit JsonFields(std::string source) : source_(std::move(source)) {}
  [[noreturn]] void fail(const std::string& field, const std::string& problem) const {
    throw InputError(source_ + ": field '" + field + "' " + problem);
  }
  QJsonValue member(const QJsonObject& o, const std::string& prefix, const char* key) const {
    const QJsonValue v = o.value(key);
    if (v.isUndefined()) fail(prefix + key, "is missing");
    return v;
  }
  double number(const QJsonObject& o, const std::string& prefix, const char* key) const {
    const QJsonValue v = member(o, prefix, key);
    if (!v.isDouble() || !std::isfinite(v.toDouble()))
      fail(prefix + key, "must be a finite number");
    return v.toDouble();
  }
  int integer(const QJsonObject& o, const std::string& prefix, const char* key) const {
    const double d = number(o, prefix, key);
    if (d != std::floor(d) || std::fabs(d) > 1e9) fail(prefix + key, "must be an integer");
    return static_cast<int>(d);
  }
  std::string text(const QJsonObject& o, const std::string& prefix, const char* key) const {
    const QJsonValue v = member(o, prefix, key);
    if (!v.isString()) fail(prefix + key, "must be a string");
    return v.toString().toStdString();
  }
  QJsonObject object(const QJsonObject& o, const std::string& prefix, const char* key) const {
    const QJsonValue v = member(o, prefix, key);
    if (!v.isObject()) fail(prefix + key, "must be an object");
    return v.toObject();
  }
  QJsonArray array(const QJsonObject& o, const std::string& prefix, const char* key) const {
    const QJsonValue v = member(o, prefix, key);
    if (!v.isArray()) fail(prefix + key, "must be an array");
    return v.toArray();
  }

 private:
  std::string source_;
};

// A phase file name must stay inside the study folder.
void check_plain_name(const JsonFields& j, const std::string& field, const std::string& name) {
  if (name.empty() || name.find('/') != std::string::npos || name.find('\\') != std::string::npos ||
      name == "." || name == "..")
    j.fail(field, "must be a plain file name inside the study folder, got '" + name + "'");
}

}  // namespace

std::string phase_volume_name(int phase) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "phase_%02d.nrrd", phase);
  return buf;
}

std::string phase_coverage_name(int phase) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "phase_%02d_coverage.nrrd", phase);
  return buf;
}

std::string sha256_hex(const void* data, std::size_t size) {
  const QByteArray digest = QCryptographicHash::hash(
      QByteArrayView(static_cast<const char*>(data), static_cast<qsizetype>(size)),
      QCryptographicHash::Sha256);
  return digest.toHex().toStdString();
}

std::string sha256_file(const fs::path& path) {
  require_regular_file(path, "the input");
  QFile file(q(path.string()));
  if (!file.open(QIODevice::ReadOnly))
    throw InputError(path.string() + ": cannot open to checksum");
  QCryptographicHash hash(QCryptographicHash::Sha256);
  if (!hash.addData(&file)) throw InputError(path.string() + ": read failed while checksumming");
  return hash.result().toHex().toStdString();
}

void write_study_json(const fs::path& path, const StudyRecord& s) {
  QJsonObject root;
  root["format"] = kStudyFormat;
  root["version"] = kStudyVersion;
  root["grid"] = grid_json(s.grid);
  root["fields"] = string_array(s.fields);
  root["intensity_scale"] = q(s.intensity_scale);
  root["encoding"] = s.encoding == grid::NrrdEncoding::gzip ? "gzip" : "raw";
  root["phase_count"] = static_cast<int>(s.phases.size());
  QJsonArray phases;
  for (const auto& p : s.phases) {
    QJsonObject o;
    o["index"] = p.index;
    o["volume"] = q(p.volume);
    o["coverage"] = q(p.coverage);
    if (p.time_after_r_s) o["time_after_r_s"] = *p.time_after_r_s;
    phases.append(o);
  }
  root["phases"] = phases;
  QJsonObject gating;
  gating["source"] = q(s.gating.source);
  if (s.gating.interval_s) gating["interval_s"] = *s.gating.interval_s;
  if (s.gating.arrhythmia_tolerance)
    gating["arrhythmia_tolerance"] = *s.gating.arrhythmia_tolerance;
  if (!s.gating.r_peaks_s.empty()) {
    QJsonArray peaks;
    for (const double t : s.gating.r_peaks_s) peaks.append(t);
    gating["r_peaks_s"] = peaks;
  }
  root["gating"] = gating;
  root["probe"] = "probe.json";  // the geometry used, copied beside study.json

  QJsonObject provenance;
  provenance["created_by"] = q(std::string("echo4d ") + ECHO4D_VERSION + " sort");
  provenance["command"] = string_array(s.command);
  QJsonArray inputs;
  for (const auto& in : s.inputs) {
    QJsonObject o;
    o["role"] = q(in.role);
    o["path"] = q(in.path);
    o["bytes"] = static_cast<double>(in.bytes);
    o["sha256"] = q(in.sha256);
    inputs.append(o);
  }
  provenance["inputs"] = inputs;
  QJsonArray frames;
  for (const auto& f : s.frames) frames.append(frame_json(f));
  provenance["frames"] = frames;
  root["provenance"] = provenance;
  root["qc"] = qc_json(s.qc);
  write_text_atomically(path, QJsonDocument(root).toJson(QJsonDocument::Indented).toStdString());
  write_probe_json(path.parent_path() / "probe.json", s.probe);
}

namespace {

// The folder's identity, or {0, 0} if it cannot be stat'ed (the caller's own open then reports
// the problem).
FolderIdentity folder_identity(const fs::path& dir) {
  struct ::stat st {};
  if (::stat(dir.c_str(), &st) != 0) return {};
  return {static_cast<std::uint64_t>(st.st_dev), static_cast<std::uint64_t>(st.st_ino)};
}

void require_same_folder(const fs::path& dir, const FolderIdentity& read, const char* doing) {
  if (folder_identity(dir) == read) return;
  throw InputError(dir.string() + ": the study was replaced while " + doing +
                   " (another echo4d sort --out into this folder?); its phases would come from "
                   "two acquisitions. Run again once the sort has finished.");
}

}  // namespace

Study read_study(const fs::path& dir) {
  const FolderIdentity identity = folder_identity(dir);
  const fs::path path = dir / "study.json";
  const std::string source = path.string();
  require_regular_file(path, "study.json");
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    std::error_code ec;
    throw InputError(source +
                     (fs::is_directory(dir, ec)
                          ? ": cannot open (is this folder a study written by echo4d sort?)"
                          : ": the study folder does not exist"));
  }
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  QJsonParseError err;
  const QJsonDocument doc = QJsonDocument::fromJson(QByteArray::fromStdString(text), &err);
  if (err.error != QJsonParseError::NoError)
    throw InputError(source + ": invalid JSON at byte " + std::to_string(err.offset) + ": " +
                     err.errorString().toStdString());
  if (!doc.isObject()) throw InputError(source + ": the top level must be a JSON object");
  const QJsonObject root = doc.object();
  const JsonFields j(source);
  if (j.text(root, "", "format") != kStudyFormat)
    j.fail("format", std::string("must be \"") + kStudyFormat + "\"");
  if (j.integer(root, "", "version") != kStudyVersion)
    j.fail("version",
           "is not " + std::to_string(kStudyVersion) + " (the version this echo4d reads)");

  Study study;
  study.dir = dir;
  study.identity = identity;
  StudyRecord& r = study.record;
  const QJsonObject g = j.object(root, "", "grid");
  if (j.text(g, "grid.", "type") != "cylindrical") j.fail("grid.type", "must be \"cylindrical\"");
  r.grid.nr = j.integer(g, "grid.", "nr");
  r.grid.ny = j.integer(g, "grid.", "ny");
  r.grid.nphi = j.integer(g, "grid.", "nphi");
  r.grid.dr = j.number(g, "grid.", "dr_mm");
  r.grid.y0 = j.number(g, "grid.", "y0_mm");
  r.grid.dy = j.number(g, "grid.", "dy_mm");
  r.grid.phi0 = j.number(g, "grid.", "phi0_deg") / kDegPerRad;
  r.grid.validate(source + ": grid");
  for (const auto& v : j.array(root, "", "fields")) {
    if (!v.isString()) j.fail("fields", "must be an array of names");
    r.fields.push_back(v.toString().toStdString());
  }
  if (r.fields.empty()) j.fail("fields", "is empty");
  r.intensity_scale = root.value("intensity_scale").toString().toStdString();
  const int count = j.integer(root, "", "phase_count");
  const QJsonArray phases = j.array(root, "", "phases");
  if (count < 1 || phases.size() != count)
    j.fail("phases", "must list phase_count (" + std::to_string(count) + ") phases");
  for (qsizetype p = 0; p < phases.size(); ++p) {
    const std::string prefix = "phases[" + std::to_string(p) + "].";
    if (!phases[p].isObject()) j.fail(prefix, "must be an object");
    const QJsonObject o = phases[p].toObject();
    StudyPhase ph;
    ph.index = j.integer(o, prefix, "index");
    if (ph.index != p) j.fail(prefix + "index", "must be " + std::to_string(p));
    ph.volume = j.text(o, prefix, "volume");
    ph.coverage = j.text(o, prefix, "coverage");
    check_plain_name(j, prefix + "volume", ph.volume);
    check_plain_name(j, prefix + "coverage", ph.coverage);
    if (o.contains("time_after_r_s")) ph.time_after_r_s = j.number(o, prefix, "time_after_r_s");
    for (const auto& name : {ph.volume, ph.coverage}) {
      std::error_code ec;
      if (!fs::is_regular_file(dir / name, ec))
        j.fail(prefix, "names " + name + ", which is missing from " + dir.string());
    }
    r.phases.push_back(ph);
  }
  const QJsonObject gating = j.object(root, "", "gating");
  r.gating.source = gating.value("source").toString().toStdString();
  if (gating.contains("interval_s"))
    r.gating.interval_s = j.number(gating, "gating.", "interval_s");
  if (gating.contains("arrhythmia_tolerance"))
    r.gating.arrhythmia_tolerance = j.number(gating, "gating.", "arrhythmia_tolerance");
  if (gating.contains("r_peaks_s")) {
    // Optional (studies sorted before it was written have none): finite and increasing, as
    // ekg.csv itself must be.
    for (const auto& v : j.array(gating, "gating.", "r_peaks_s")) {
      if (!v.isDouble() || !std::isfinite(v.toDouble()))
        j.fail("gating.r_peaks_s", "must hold finite numbers");
      if (!r.gating.r_peaks_s.empty() && !(v.toDouble() > r.gating.r_peaks_s.back()))
        j.fail("gating.r_peaks_s", "must increase strictly");
      r.gating.r_peaks_s.push_back(v.toDouble());
    }
  }
  const std::string probe_name = j.text(root, "", "probe");
  check_plain_name(j, "probe", probe_name);
  r.probe = read_probe_json(dir / probe_name);

  const QJsonObject qc = j.object(root, "", "qc");
  r.qc.frames_listed = j.integer(qc, "qc.", "frames_listed");
  r.qc.frames_read = j.integer(qc, "qc.", "frames_read");
  r.qc.frames_used = j.integer(qc, "qc.", "frames_used");
  for (const auto& v : j.array(qc, "qc.", "gaps")) {
    const QJsonObject o = v.toObject();
    GapCell gap;
    gap.angle_slot = j.integer(o, "qc.gaps.", "angle_slot");
    gap.angle_deg = j.number(o, "qc.gaps.", "angle_deg");
    gap.phase = j.integer(o, "qc.gaps.", "phase");
    gap.cause = o.value("cause").toString().toStdString();
    gap.filled = o.value("filled").toBool();
    r.qc.gaps.push_back(gap);
  }
  if (qc.contains("rejected_beats"))
    for (const auto& v : j.array(qc, "qc.", "rejected_beats")) {
      const QJsonObject o = v.toObject();
      RejectedBeat beat;
      beat.index = j.integer(o, "qc.rejected_beats.", "index");
      beat.start_s = j.number(o, "qc.rejected_beats.", "start_s");
      beat.rr_s = j.number(o, "qc.rejected_beats.", "rr_s");
      beat.frames = j.integer(o, "qc.rejected_beats.", "frames");
      r.qc.rejected_beats.push_back(beat);
    }
  if (qc.contains("median_rr_s")) r.qc.median_rr_s = j.number(qc, "qc.", "median_rr_s");
  for (const auto& v : j.array(qc, "qc.", "warnings"))
    r.qc.warnings.push_back(v.toString().toStdString());
  for (const auto& v : j.array(qc, "qc.", "notes"))
    r.qc.notes.push_back(v.toString().toStdString());
  const QJsonObject angles = j.object(qc, "qc.", "angles");
  r.qc.angles.angle_count = j.integer(angles, "qc.angles.", "angle_count");
  r.qc.angles.spacing_deg = j.number(angles, "qc.angles.", "spacing_deg");
  r.qc.angles.phi0_deg = j.number(angles, "qc.angles.", "phi0_deg");
  r.qc.angles.max_irregularity = j.number(angles, "qc.angles.", "max_irregularity");
  r.qc.angles.resampled = angles.value("resampled").toBool();
  require_same_folder(dir, identity, "study.json was being read");
  return study;
}

grid::CylindricalNrrd load_phase(const Study& study, int index) {
  const auto& phases = study.record.phases;
  if (index < 0 || index >= static_cast<int>(phases.size()))
    throw InputError(study.dir.string() + ": no phase " + std::to_string(index) +
                     " (the study has " + std::to_string(phases.size()) + ")");
  const StudyPhase& p = phases[index];
  require_same_folder(study.dir, study.identity, "it was being read");
  grid::CylindricalNrrd v =
      grid::read_cylindrical_nrrd(study.dir / p.volume, study.dir / p.coverage);
  // After the read too: the sorter's rename could fall between the two files of this phase.
  require_same_folder(study.dir, study.identity, "it was being read");
  if (!(v.volume.grid() == study.record.grid))
    throw InputError((study.dir / p.volume).string() + ": grid " + v.volume.grid().to_string() +
                     " differs from study.json's " + study.record.grid.to_string());
  if (v.phase != index)
    throw InputError((study.dir / p.volume).string() + ": echo4d_phase is " +
                     std::to_string(v.phase) + ", study.json lists it as phase " +
                     std::to_string(index));
  if (v.volume.field_names() != study.record.fields)
    throw InputError((study.dir / p.volume).string() + ": its fields differ from study.json's");
  return v;
}

}  // namespace echo4d::acquisition
