#include "acquisition/study_export.h"

#include <vtkFloatArray.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkStructuredGrid.h>
#include <vtkUnsignedCharArray.h>
#include <vtkXMLStructuredGridWriter.h>

#include <cmath>
#include <cstdio>
#include <sstream>

#include "render/util/atomic_file.h"
#include "render/util/error.h"

namespace echo4d::acquisition {
namespace fs = std::filesystem;

namespace {

std::string vts_name(int phase) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "phase_%02d.vts", phase);
  return buf;
}

void write_vts(const fs::path& path, const grid::CylindricalVolume& v) {
  const grid::CylindricalGrid& g = v.grid();
  const int nk = g.nphi + 1;  // k = nphi repeats k = 0 to close the seam
  vtkNew<vtkStructuredGrid> sg;
  sg->SetDimensions(g.nr, g.ny, nk);
  vtkNew<vtkPoints> points;
  points->SetDataTypeToDouble();
  points->SetNumberOfPoints(static_cast<vtkIdType>(g.nr) * g.ny * nk);
  std::vector<vtkNew<vtkFloatArray>> fields(v.field_count());
  for (int f = 0; f < v.field_count(); ++f) {
    fields[f]->SetName(v.field_names()[f].c_str());
    fields[f]->SetNumberOfTuples(points->GetNumberOfPoints());
  }
  vtkNew<vtkUnsignedCharArray> coverage;
  coverage->SetName("coverage");
  coverage->SetNumberOfTuples(points->GetNumberOfPoints());
  vtkIdType id = 0;
  for (int k = 0; k < nk; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i, ++id) {
        const Eigen::Vector3d p = g.cartesian(i, j, k);
        points->SetPoint(id, p.x(), p.y(), p.z());
        for (int f = 0; f < v.field_count(); ++f) fields[f]->SetValue(id, v.at(f, i, j, k));
        coverage->SetValue(id, v.coverage_at(i, j, k));
      }
  sg->SetPoints(points);
  for (auto& f : fields) sg->GetPointData()->AddArray(f);
  sg->GetPointData()->AddArray(coverage);
  if (v.field_count() > 0) sg->GetPointData()->SetActiveScalars(v.field_names()[0].c_str());

  write_file_atomically(path, [&](const fs::path& tmp) {
    vtkNew<vtkXMLStructuredGridWriter> writer;
    writer->SetFileName(tmp.c_str());
    writer->SetInputData(sg);
    writer->SetDataModeToBinary();
    if (writer->Write() != 1) throw InputError(path.string() + ": VTK could not write the grid");
  });
}

std::string pvd_text(const Study& study) {
  std::ostringstream x;
  x.precision(17);
  x << "<?xml version=\"1.0\"?>\n"
    << "<!-- echo4d study " << study.dir.string() << ": one structured grid per cardiac phase -->\n"
    << "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
    << "  <Collection>\n";
  for (const StudyPhase& p : study.record.phases) {
    const double t = p.time_after_r_s ? *p.time_after_r_s : static_cast<double>(p.index);
    x << "    <DataSet timestep=\"" << t << "\" group=\"\" part=\"0\" file=\"" << vts_name(p.index)
      << "\"/>\n";
  }
  x << "  </Collection>\n</VTKFile>\n";
  return x.str();
}

}  // namespace

void export_pvd(const Study& study, const fs::path& out_given) {
  fs::path out_dir = out_given.lexically_normal();  // without a trailing separator (see sorter)
  if (out_dir.filename().empty() && out_dir.has_parent_path()) out_dir = out_dir.parent_path();
  const fs::path inputs[] = {study.dir};
  check_output_apart(out_dir, inputs);
  std::error_code ec;
  if (fs::exists(out_dir, ec) && !fs::exists(out_dir / "study.pvd", ec))
    throw InputError(out_dir.string() +
                     ": exists and is not an echo4d export (no study.pvd); refusing to replace it");
  write_directory_atomically(out_dir, [&](const fs::path& tmp) {
    for (const StudyPhase& p : study.record.phases)
      write_vts(tmp / vts_name(p.index), load_phase(study, p.index).volume);
    write_text_atomically(tmp / "study.pvd", pvd_text(study));
  });
}

}  // namespace echo4d::acquisition
