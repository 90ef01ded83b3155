#include "recon/grid/rect_volume.h"

#include <vtkCallbackCommand.h>
#include <vtkCommand.h>
#include <vtkDataArray.h>
#include <vtkDoubleArray.h>
#include <vtkImageData.h>
#include <vtkMatrix3x3.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkSmartPointer.h>
#include <vtkXMLImageDataReader.h>
#include <vtkXMLImageDataWriter.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <sstream>

#include "recon/grid/limits.h"
#include "recon/grid/vti_prescan.h"
#include "recon/grid/vtk_messages.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"

namespace echo4d::grid {
namespace fs = std::filesystem;

RectVolume::RectVolume(const std::array<int, 3>& dims, const Eigen::Vector3d& origin,
                       const Eigen::Vector3d& spacing)
    : dims_(dims), origin_(origin), spacing_(spacing) {
  for (int a = 0; a < 3; ++a) {
    if (dims[a] < 2)
      throw InputError("volume needs at least 2 samples along every axis (got " +
                       std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" +
                       std::to_string(dims[2]) + ")");
    if (!std::isfinite(spacing[a]) || !(spacing[a] > 0))
      throw InputError("volume spacing must be finite and > 0 along every axis");
    if (!std::isfinite(origin[a])) throw InputError("volume origin must be finite");
    // Geometry whose arithmetic cannot overflow nor lose the spacing (recon/grid/limits.h).
    if (spacing[a] < kMinSpacing)
      throw InputError("volume spacing must be at least " + std::string(kMinSpacingText) +
                       " along every axis");
    const double last = origin[a] + (dims[a] - 1) * spacing[a];
    if (!(std::fabs(origin[a]) <= kMaxCoordinate) || !(std::fabs(last) <= kMaxCoordinate))
      throw InputError("volume reaches beyond " + std::string(kMaxCoordinateText) +
                       " from the origin along axis " + std::to_string(a));
  }
  check_volume_size("volume " + std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" +
                        std::to_string(dims[2]),
                    static_cast<std::size_t>(dims[0]), static_cast<std::size_t>(dims[1]),
                    static_cast<std::size_t>(dims[2]), 2, sizeof(double));
  const std::size_t n = static_cast<std::size_t>(dims[0]) * static_cast<std::size_t>(dims[1]) *
                        static_cast<std::size_t>(dims[2]);
  sigma_.assign(n, 0.0);
  emission_.assign(n, 0.0);
}

Eigen::AlignedBox3d RectVolume::bounds() const {
  Eigen::Vector3d extent;
  for (int a = 0; a < 3; ++a) extent[a] = (dims_[a] - 1) * spacing_[a];
  return Eigen::AlignedBox3d(origin_, origin_ + extent);
}

render::CellValues RectVolume::cell(int i, int j, int k) const {
  const auto c = cells();
  ECHO4D_CHECK_MSG(
      i >= 0 && j >= 0 && k >= 0 && i < c[0] && j < c[1] && k < c[2],
      "cell (" << i << "," << j << "," << k << ") outside " << c[0] << "x" << c[1] << "x" << c[2]);
  return cell_unchecked(i, j, k);
}

render::CellValues RectVolume::cell_unchecked(int i, int j, int k) const {
  render::CellValues out;
  const std::size_t base = index(i, j, k);
  const std::array<std::size_t, 8> offsets = corner_offsets();
  for (int c = 0; c < 8; ++c) {
    out.sigma[c] = sigma_[base + offsets[c]];
    out.emission[c] = emission_[base + offsets[c]];
  }
  return out;
}

RectVolume::Sample RectVolume::sample(const Eigen::Vector3d& world) const {
  return sample_grid(to_grid(world));
}

RectVolume::Sample RectVolume::sample_grid(const Eigen::Vector3d& grid) const {
  int cell[3];
  double frac[3];
  for (int a = 0; a < 3; ++a) {
    const double g = std::clamp(grid[a], 0.0, static_cast<double>(dims_[a] - 1));
    cell[a] = std::min(static_cast<int>(g), dims_[a] - 2);  // g >= 0, so the cast floors
    frac[a] = g - cell[a];
  }
  const render::CellValues c = cell_unchecked(cell[0], cell[1], cell[2]);
  Sample s;
  for (int corner = 0; corner < 8; ++corner) {
    const double w = ((corner & 1) ? frac[0] : 1 - frac[0]) *
                     ((corner & 2) ? frac[1] : 1 - frac[1]) *
                     ((corner & 4) ? frac[2] : 1 - frac[2]);
    s.sigma += w * c.sigma[corner];
    s.emission += w * c.emission[corner];
  }
  return s;
}

void RectVolume::validate(const std::string& what) const {
  const auto check = [&](const std::vector<double>& values, const char* name) {
    for (std::size_t n = 0; n < values.size(); ++n) {
      const double v = values[n];
      if (std::isfinite(v) && v >= 0) continue;
      const std::size_t nx = static_cast<std::size_t>(dims_[0]),
                        ny = static_cast<std::size_t>(dims_[1]);
      std::ostringstream os;
      os << what << ": " << name << " at sample (" << n % nx << ", " << (n / nx) % ny << ", "
         << n / (nx * ny) << ") is " << v << "; values must be finite and >= 0";
      throw InputError(os.str());
    }
  };
  check(sigma_, "absorption");
  check(emission_, "emission");
}

namespace {

// Collects VTK's error messages for a reader so they end up in our InputError instead of
// VTK's output window (stderr), which would print them without the file context.
struct VtkErrors {
  std::string text;
  static void callback(vtkObject*, unsigned long, void* client, void* call_data) {
    auto* self = static_cast<VtkErrors*>(client);
    if (call_data && self->text.empty())
      self->text = vtk_message_line(static_cast<const char*>(call_data));
  }
};

std::vector<double> point_array(vtkImageData* image, const char* name, const fs::path& path,
                                std::size_t expected) {
  vtkDataArray* array = image->GetPointData()->GetArray(name);
  if (!array)
    throw InputError(path.string() + ": no point-data array named '" + name +
                     "' (a .vti volume needs 'absorption' and 'emission')");
  if (array->GetNumberOfComponents() != 1)
    throw InputError(path.string() + ": array '" + name + "' has " +
                     std::to_string(array->GetNumberOfComponents()) +
                     " components; exactly 1 is required");
  if (static_cast<std::size_t>(array->GetNumberOfTuples()) != expected)
    throw InputError(path.string() + ": array '" + name + "' has " +
                     std::to_string(array->GetNumberOfTuples()) + " values, the extent needs " +
                     std::to_string(expected));
  std::vector<double> out(expected);
  for (std::size_t n = 0; n < expected; ++n) out[n] = array->GetTuple1(static_cast<vtkIdType>(n));
  return out;
}

}  // namespace

RectVolume read_vti(const fs::path& path) {
  std::error_code ec;
  require_regular_file(path, "the volume");
  if (!fs::is_regular_file(path, ec))
    throw InputError(path.string() + ": no such file (expected a VTK XML ImageData .vti)");
  vtkNew<vtkXMLImageDataReader> reader;
  VtkErrors errors;
  vtkNew<vtkCallbackCommand> on_error;
  on_error->SetCallback(&VtkErrors::callback);
  on_error->SetClientData(&errors);
  reader->AddObserver(vtkCommand::ErrorEvent, on_error);
  if (!reader->CanReadFile(path.c_str()))
    throw InputError(path.string() + ": not a readable VTK XML ImageData (.vti) file");
  prescan_vti(path);
  reader->SetFileName(path.c_str());
  reader->Update();
  vtkImageData* image = reader->GetOutput();
  if (reader->GetErrorCode() != 0 || !errors.text.empty() || !image)
    throw InputError(path.string() + ": cannot read VTK ImageData" +
                     (errors.text.empty() ? std::string() : ": " + errors.text));

  int extent[6];
  image->GetExtent(extent);
  const std::array<int, 3> dims{extent[1] - extent[0] + 1, extent[3] - extent[2] + 1,
                                extent[5] - extent[4] + 1};
  double origin[3], spacing[3];
  image->GetOrigin(origin);
  image->GetSpacing(spacing);
  vtkMatrix3x3* direction = image->GetDirectionMatrix();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      if (direction && direction->GetElement(r, c) != (r == c ? 1.0 : 0.0))
        throw InputError(path.string() +
                         ": rotated ImageData (a non-identity Direction) is not supported");
  // A sub-extent starting at e0 places sample 0 at origin + e0 * spacing.
  const Eigen::Vector3d world_origin(origin[0] + extent[0] * spacing[0],
                                     origin[1] + extent[2] * spacing[1],
                                     origin[2] + extent[4] * spacing[2]);
  RectVolume volume = [&] {
    try {
      return RectVolume(dims, world_origin, Eigen::Vector3d(spacing[0], spacing[1], spacing[2]));
    } catch (const InputError& e) {
      throw InputError(path.string() + ": " + e.what());
    }
  }();
  volume.sigma_values() = point_array(image, "absorption", path, volume.sample_count());
  volume.emission_values() = point_array(image, "emission", path, volume.sample_count());
  volume.validate(path.string());
  return volume;
}

void write_vti(const fs::path& path, const RectVolume& volume) {
  vtkNew<vtkImageData> image;
  image->SetDimensions(volume.dims()[0], volume.dims()[1], volume.dims()[2]);
  image->SetOrigin(volume.origin().data());
  image->SetSpacing(volume.spacing().data());
  const auto add = [&](const char* name, const std::vector<double>& values) {
    vtkNew<vtkDoubleArray> array;
    array->SetName(name);
    array->SetNumberOfComponents(1);
    array->SetNumberOfTuples(static_cast<vtkIdType>(values.size()));
    for (std::size_t n = 0; n < values.size(); ++n)
      array->SetValue(static_cast<vtkIdType>(n), values[n]);
    image->GetPointData()->AddArray(array);
  };
  add("absorption", volume.sigma_values());
  add("emission", volume.emission_values());
  write_file_atomically(path, [&](const fs::path& tmp) {
    vtkNew<vtkXMLImageDataWriter> writer;
    writer->SetFileName(tmp.c_str());
    writer->SetInputData(image);
    writer->SetDataModeToAppended();
    writer->EncodeAppendedDataOff();
    writer->SetCompressorTypeToZLib();
    if (writer->Write() != 1) throw InputError(path.string() + ": cannot write .vti file");
  });
}

}  // namespace echo4d::grid
