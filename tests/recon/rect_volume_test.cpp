// RectVolume: .vti round trips (our writer and VTK's own writer in every encoding), the reader's
// rejection of bad files, cell corner order and trilinear sampling.
#include "recon/grid/rect_volume.h"

#include <gtest/gtest.h>
#include <unistd.h>
#include <vtkCellData.h>
#include <vtkDoubleArray.h>
#include <vtkFloatArray.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkUnsignedCharArray.h>
#include <vtkXMLImageDataWriter.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>

#include "render/util/error.h"
#include "tests/scratch_dir.h"

namespace echo4d::grid {
namespace {
namespace fs = std::filesystem;

class TempDir {
 public:
  TempDir() {
    path_ = fs::temp_directory_path() /
            ("echo4d_rect_volume_" + std::to_string(::getpid()) + "_" + std::to_string(counter_++));
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  fs::path operator/(const std::string& name) const { return path_ / name; }
  const fs::path& path() const { return path_; }

 private:
  static inline int counter_ = 0;
  fs::path path_;
};

RectVolume random_volume(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  RectVolume v({4, 3, 5}, Eigen::Vector3d(-1.5, 2.25, 10), Eigen::Vector3d(0.5, 1.75, 0.125));
  for (auto& s : v.sigma_values()) s = u(rng);
  for (auto& e : v.emission_values()) e = 3 * u(rng);
  v.sigma_values()[7] = 0;          // exact zeros survive
  v.emission_values()[3] = 1e-300;  // so do denormal-adjacent values (double storage)
  return v;
}

void expect_same(const RectVolume& a, const RectVolume& b) {
  EXPECT_EQ(a.dims(), b.dims());
  EXPECT_EQ(a.origin(), b.origin());
  EXPECT_EQ(a.spacing(), b.spacing());
  EXPECT_EQ(a.sigma_values(), b.sigma_values());
  EXPECT_EQ(a.emission_values(), b.emission_values());
}

TEST(RectVolume, VtiRoundTripKeepsAnisotropicSpacingOriginAndEveryBit) {
  TempDir dir;
  const RectVolume v = random_volume(7);
  write_vti(dir / "v.vti", v);
  expect_same(v, read_vti(dir / "v.vti"));
  // Atomic: nothing else left in the directory.
  int files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir.path())) ++files;
  EXPECT_EQ(files, 1);
}

// Files written by VTK itself (not by write_vti), in each encoding VTK offers, with float32 and
// uint8 arrays: our reader must give the same values (converted exactly to double).
TEST(RectVolume, ReadsEveryEncodingVtkWrites) {
  TempDir dir;
  for (int mode = 0; mode < 4; ++mode) {
    vtkNew<vtkImageData> image;
    image->SetExtent(2, 5, 0, 2, 1, 2);  // a sub-extent: sample 0 sits at origin + 2·sx
    image->SetOrigin(1, 2, 3);
    image->SetSpacing(0.5, 0.25, 2);
    vtkNew<vtkFloatArray> sigma;
    sigma->SetName("absorption");
    vtkNew<vtkUnsignedCharArray> emission;
    emission->SetName("emission");
    const vtkIdType n = image->GetNumberOfPoints();
    for (vtkIdType i = 0; i < n; ++i) {
      sigma->InsertNextValue(0.1f * static_cast<float>(i) + 0.3f);
      emission->InsertNextValue(static_cast<unsigned char>(i % 256));
    }
    image->GetPointData()->AddArray(sigma);
    image->GetPointData()->AddArray(emission);
    vtkNew<vtkXMLImageDataWriter> writer;
    const fs::path file = dir / ("mode" + std::to_string(mode) + ".vti");
    writer->SetFileName(file.c_str());
    writer->SetInputData(image);
    if (mode == 0) writer->SetDataModeToAscii();
    if (mode == 1) writer->SetDataModeToBinary();
    if (mode == 2) writer->SetDataModeToAppended();
    if (mode == 3) {
      writer->SetDataModeToAppended();
      writer->EncodeAppendedDataOff();
      writer->SetCompressorTypeToNone();
    }
    ASSERT_EQ(writer->Write(), 1);
    const RectVolume v = read_vti(file);
    EXPECT_EQ(v.dims(), (std::array<int, 3>{4, 3, 2})) << "mode " << mode;
    EXPECT_EQ(v.origin(), Eigen::Vector3d(1 + 2 * 0.5, 2, 3 + 1 * 2)) << "mode " << mode;
    EXPECT_EQ(v.spacing(), Eigen::Vector3d(0.5, 0.25, 2));
    for (vtkIdType i = 0; i < n; ++i) {
      EXPECT_EQ(v.sigma_values()[i], static_cast<double>(0.1f * static_cast<float>(i) + 0.3f));
      EXPECT_EQ(v.emission_values()[i], static_cast<double>(i % 256));
    }
  }
}

fs::path write_with_vtk(const fs::path& file, bool with_absorption, int components,
                        double bad_value) {
  vtkNew<vtkImageData> image;
  image->SetDimensions(3, 3, 3);
  vtkNew<vtkDoubleArray> sigma, emission;
  sigma->SetName("absorption");
  sigma->SetNumberOfComponents(components);
  emission->SetName("emission");
  for (int i = 0; i < 27; ++i) {
    for (int c = 0; c < components; ++c) sigma->InsertNextValue(i == 13 ? bad_value : 1.0);
    emission->InsertNextValue(1.0);
  }
  if (with_absorption) image->GetPointData()->AddArray(sigma);
  image->GetPointData()->AddArray(emission);
  vtkNew<vtkXMLImageDataWriter> writer;
  writer->SetFileName(file.c_str());
  writer->SetInputData(image);
  writer->Write();
  return file;
}

void expect_input_error(const fs::path& file, const std::string& fragment) {
  try {
    read_vti(file);
    ADD_FAILURE() << "no error for " << file;
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(file.string()), std::string::npos) << what;
    EXPECT_NE(what.find(fragment), std::string::npos) << what;
  }
}

TEST(RectVolume, ReaderRejectsBadFilesNamingTheFileAndProblem) {
  TempDir dir;
  expect_input_error(dir / "absent.vti", "no such file");
  { std::ofstream(dir / "garbage.vti") << "this is not xml at all"; }
  expect_input_error(dir / "garbage.vti", "");
  {
    std::ofstream(dir / "truncated.vti") << "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" ";
  }
  expect_input_error(dir / "truncated.vti", "");
  expect_input_error(write_with_vtk(dir / "noabs.vti", false, 1, 1.0), "absorption");
  expect_input_error(write_with_vtk(dir / "vec.vti", true, 3, 1.0), "components");
  expect_input_error(write_with_vtk(dir / "neg.vti", true, 1, -0.5), "(1, 1, 1)");
  expect_input_error(write_with_vtk(dir / "nan.vti", true, 1, std::nan("")), "absorption");
  expect_input_error(
      write_with_vtk(dir / "inf.vti", true, 1, std::numeric_limits<double>::infinity()), "finite");
}

// What VTK's reader takes on trust is checked from the XML first: a Piece smaller than the
// WholeExtent (VTK left the rest uninitialised: estimates changed run to run), Origin or Spacing
// that do not parse (VTK used 0 and 1), and a WholeExtent beyond the volume budget (a 500-byte
// file took gigabytes before failing).
TEST(RectVolume, ReaderChecksExtentsOriginAndSpacingBeforeVtkAllocates) {
  TempDir dir;
  const auto ascii_vti = [&](const std::string& name, const std::string& whole,
                             const std::string& piece, const std::string& origin,
                             const std::string& spacing) {
    std::string values;
    for (int i = 0; i < 8; ++i) values += "1 ";
    const fs::path p = dir / name;
    std::ofstream(p) << "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"0.1\" "
                        "byte_order=\"LittleEndian\">\n<ImageData WholeExtent=\""
                     << whole << "\" Origin=\"" << origin << "\" Spacing=\"" << spacing
                     << "\">\n<Piece Extent=\"" << piece << "\"><PointData>\n"
                     << "<DataArray type=\"Float64\" Name=\"absorption\" format=\"ascii\">"
                     << values << "</DataArray>\n"
                     << "<DataArray type=\"Float64\" Name=\"emission\" format=\"ascii\">" << values
                     << "</DataArray>\n</PointData></Piece></ImageData></VTKFile>\n";
    return p;
  };
  // The well-formed file reads.
  const RectVolume good =
      read_vti(ascii_vti("good.vti", "0 1 0 1 0 1", "0 1 0 1 0 1", "1 2 3", "0.5 0.5 2"));
  EXPECT_EQ(good.origin(), Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(good.spacing(), Eigen::Vector3d(0.5, 0.5, 2));
  expect_input_error(ascii_vti("piece.vti", "0 3 0 1 0 1", "0 1 0 1 0 1", "0 0 0", "1 1 1"),
                     "is not the WholeExtent");
  expect_input_error(ascii_vti("spacing.vti", "0 1 0 1 0 1", "0 1 0 1 0 1", "0 0 0", "1 x 1"),
                     "Spacing=\"1 x 1\" is not 3 finite numbers");
  expect_input_error(ascii_vti("origin.vti", "0 1 0 1 0 1", "0 1 0 1 0 1", "0 0", "1 1 1"),
                     "Origin=\"0 0\" is not 3 finite numbers");
  expect_input_error(ascii_vti("extent.vti", "0 1 0 x 0 1", "0 1 0 1 0 1", "0 0 0", "1 1 1"),
                     "WholeExtent");
  expect_input_error(
      ascii_vti("huge.vti", "0 99999 0 99999 0 9999", "0 99999 0 99999 0 9999", "0 0 0", "1 1 1"),
      "more than the");
  // 200,000 nested elements crashed VTK's parser; padding in front must not hide them.
  {
    std::ofstream deep(dir / "deep.vti");
    deep << "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"0.1\">"
         << std::string(2 << 20, ' ');
    for (int i = 0; i < 200000; ++i) deep << "<a>";
    for (int i = 0; i < 200000; ++i) deep << "</a>";
    deep << "</VTKFile>\n";
  }
  expect_input_error(dir / "deep.vti", "nested more than 64 deep");
}

// VTK's reader took the first values an inline array needs and ignored the rest, so a file with
// more values than samples (or a binary header claiming more bytes) read as if it were right;
// fewer failed with a message about the piece. Both are refused naming the array and the counts,
// while every layout VTK writes (ascii, inline binary and appended raw or base64, with and
// without compression, 64-bit headers, extra point arrays with several components, cell arrays)
// still reads.
TEST(RectVolume, InlineArraysMustHoldExactlyTheValuesTheExtentNeeds) {
  TempDir dir;
  for (int mode = 0; mode < 7; ++mode) {
    vtkNew<vtkImageData> image;
    image->SetExtent(0, 2, 0, 1, 0, 3);
    vtkNew<vtkDoubleArray> sigma, emission, normals, cell_values;
    sigma->SetName("absorption");
    emission->SetName("emission");
    normals->SetName("normals");
    normals->SetNumberOfComponents(3);
    cell_values->SetName("per_cell");
    for (vtkIdType i = 0; i < image->GetNumberOfPoints(); ++i) {
      sigma->InsertNextValue(static_cast<double>(i));
      emission->InsertNextValue(0.5);
      for (int c = 0; c < 3; ++c) normals->InsertNextValue(c);
    }
    for (vtkIdType i = 0; i < image->GetNumberOfCells(); ++i) cell_values->InsertNextValue(1.0);
    image->GetPointData()->AddArray(sigma);
    image->GetPointData()->AddArray(emission);
    image->GetPointData()->AddArray(normals);
    image->GetCellData()->AddArray(cell_values);
    vtkNew<vtkXMLImageDataWriter> writer;
    const fs::path file = dir / ("inline" + std::to_string(mode) + ".vti");
    writer->SetFileName(file.c_str());
    writer->SetInputData(image);
    if (mode == 0) writer->SetDataModeToAscii();
    if (mode >= 1) writer->SetDataModeToBinary();
    if (mode >= 4) writer->SetDataModeToAppended();
    if (mode == 5 || mode == 6) writer->EncodeAppendedDataOff();
    if (mode == 2 || mode == 5) writer->SetCompressorTypeToNone();
    if (mode == 3 || mode == 6) writer->SetHeaderTypeToUInt64();
    ASSERT_EQ(writer->Write(), 1);
    const RectVolume v = read_vti(file);
    EXPECT_EQ(v.sigma_values()[23], 23.0) << "mode " << mode;
  }

  const auto ascii = [&](const std::string& name, int values) {
    std::string absorption;
    for (int i = 0; i < values; ++i) absorption += std::to_string(i) + " ";
    const fs::path p = dir / name;
    std::ofstream(p) << "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"0.1\" "
                        "byte_order=\"LittleEndian\">\n<ImageData WholeExtent=\"0 1 0 1 0 1\" "
                        "Origin=\"0 0 0\" Spacing=\"1 1 1\">\n<Piece Extent=\"0 1 0 1 0 1\">"
                        "<PointData>\n<DataArray type=\"Float64\" Name=\"absorption\" "
                        "format=\"ascii\">\n"
                     << absorption << "\n</DataArray>\n"
                     << "<DataArray type=\"Float64\" Name=\"emission\" format=\"ascii\">1 1 1 1 1 "
                        "1 1 1</DataArray>\n</PointData></Piece></ImageData></VTKFile>\n";
    return p;
  };
  EXPECT_EQ(read_vti(ascii("eight.vti", 8)).sigma_values()[7], 7.0);
  {
    // An array with an offset in a file without appended data: VTK would read its header from
    // the start of the file (the XML text, decoded as base64), so it is refused, naming it.
    std::string text = echo4d::testing::read_file(ascii("template.vti", 9));
    text.insert(text.find("<DataArray"),
                "<DataArray type=\"Float64\" Name=\"extra\" format=\"appended\" "
                "offset=\"0\"></DataArray>\n");
    std::ofstream(dir / "appended_first.vti") << text;
    expect_input_error(dir / "appended_first.vti",
                       "DataArray 'extra' has an offset, but the file has no <AppendedData>");
  }
  for (const int n : {9, 7, 16})
    expect_input_error(ascii("ascii" + std::to_string(n) + ".vti", n),
                       "DataArray 'absorption' (ascii) holds " + std::to_string(n) +
                           " values, but the extent 0 1 0 1 0 1 needs 8 values");

  // Inline binary: a UInt32 byte count, then the doubles, each base64-encoded (as VTK writes).
  const auto base64 = [](const std::string& bytes) {
    static const char* digits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    for (std::size_t i = 0; i < bytes.size(); i += 3) {
      std::uint32_t group = 0;
      for (std::size_t b = 0; b < 3; ++b)
        group =
            (group << 8) | (i + b < bytes.size() ? static_cast<unsigned char>(bytes[i + b]) : 0u);
      for (std::size_t d = 0; d < 4; ++d)
        out += d <= (bytes.size() - i) ? digits[(group >> (18 - 6 * d)) & 63] : '=';
    }
    return out;
  };
  for (const int n : {9, 7}) {
    std::string data;
    for (int i = 0; i < n; ++i) {
      const double x = 1.0;
      data.append(reinterpret_cast<const char*>(&x), sizeof x);
    }
    const std::uint32_t count = static_cast<std::uint32_t>(data.size());
    const std::string encoded =
        base64(std::string(reinterpret_cast<const char*>(&count), sizeof count)) + base64(data);
    std::string text = echo4d::testing::read_file(ascii("template.vti", 8));
    const std::string from = "format=\"ascii\">\n0 1 2 3 4 5 6 7 \n";
    ASSERT_NE(text.find(from), std::string::npos);
    text.replace(text.find(from), from.size(), "format=\"binary\">" + encoded);
    const fs::path p = dir / ("binary" + std::to_string(n) + ".vti");
    std::ofstream(p) << text;
    expect_input_error(p, "DataArray 'absorption' (binary) holds " + std::to_string(8 * n) +
                              " bytes, " + std::to_string(n) +
                              " values, but the extent 0 1 0 1 0 1 needs 8 values");
  }
}

// Appended arrays (raw or base64) are checked the same way, from each array's header at its
// offset: VTK read an absorption block declaring 9 doubles as the 8 the extent needs.
TEST(RectVolume, AppendedArraysMustHoldExactlyTheValuesTheExtentNeeds) {
  TempDir dir;
  const auto block = [](int values) {
    std::string out;
    const std::uint32_t bytes = static_cast<std::uint32_t>(values * sizeof(double));
    out.append(reinterpret_cast<const char*>(&bytes), sizeof bytes);
    for (int i = 0; i < values; ++i) {
      const double x = 1.0;
      out.append(reinterpret_cast<const char*>(&x), sizeof x);
    }
    return out;
  };
  const auto appended_vti = [&](const std::string& name, int absorption_values) {
    const std::string a = block(absorption_values), e = block(8);
    const fs::path p = dir / name;
    std::ofstream(p, std::ios::binary)
        << "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"0.1\" "
           "byte_order=\"LittleEndian\">\n<ImageData WholeExtent=\"0 1 0 1 0 1\" Origin=\"0 0 "
           "0\" Spacing=\"1 1 1\">\n<Piece Extent=\"0 1 0 1 0 1\"><PointData>\n"
           "<DataArray type=\"Float64\" Name=\"absorption\" format=\"appended\" offset=\"0\"/>\n"
           "<DataArray type=\"Float64\" Name=\"emission\" format=\"appended\" offset=\""
        << a.size()
        << "\"/>\n</PointData></Piece></ImageData>\n<AppendedData encoding=\"raw\">\n   _" << a << e
        << "\n</AppendedData>\n</VTKFile>\n";
    return p;
  };
  EXPECT_EQ(read_vti(appended_vti("eight.vti", 8)).sigma_values()[7], 1.0);
  for (const int n : {9, 7})
    expect_input_error(appended_vti("appended" + std::to_string(n) + ".vti", n),
                       "DataArray 'absorption' (appended) holds " + std::to_string(8 * n) +
                           " bytes, " + std::to_string(n) +
                           " values, but the extent 0 1 0 1 0 1 needs 8 values");
}

TEST(RectVolume, RejectsDegenerateGeometry) {
  EXPECT_THROW(RectVolume({1, 3, 3}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones()), InputError);
  EXPECT_THROW(RectVolume({3, 3, 3}, Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 0, 1)),
               InputError);
  EXPECT_THROW(RectVolume({3, 3, 3}, Eigen::Vector3d::Zero(), Eigen::Vector3d(1, -1, 1)),
               InputError);
}

TEST(RectVolume, CellCornerOrderAndTrilinearSampling) {
  const RectVolume v = random_volume(11);
  const auto c = v.cell(2, 1, 3);
  for (int corner = 0; corner < 8; ++corner) {
    const int a = corner & 1, b = (corner >> 1) & 1, d = (corner >> 2) & 1;
    EXPECT_EQ(c.sigma[corner], v.sigma(2 + a, 1 + b, 3 + d));
    EXPECT_EQ(c.emission[corner], v.emission(2 + a, 1 + b, 3 + d));
  }
  // At a sample point the trilinear value is the sample itself.
  const Eigen::Vector3d p = v.origin() + Eigen::Vector3d(2, 1, 3).cwiseProduct(v.spacing());
  EXPECT_NEAR(v.sample(p).sigma, v.sigma(2, 1, 3), 1e-15);
  // A linear field is reproduced exactly by trilinear interpolation.
  RectVolume lin({3, 4, 5}, Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(0.5, 2, 1));
  for (int k = 0; k < 5; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 3; ++i) {
        const Eigen::Vector3d w =
            lin.origin() + Eigen::Vector3d(i, j, k).cwiseProduct(lin.spacing());
        lin.set(i, j, k, 1 + w.x() + 2 * w.y() + 3 * w.z(), 0);
      }
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  for (int n = 0; n < 100; ++n) {
    const Eigen::Vector3d w = lin.bounds().min() + lin.bounds().diagonal().cwiseProduct(
                                                       Eigen::Vector3d(u(rng), u(rng), u(rng)));
    EXPECT_NEAR(lin.sample(w).sigma, 1 + w.x() + 2 * w.y() + 3 * w.z(), 1e-12);
  }
  EXPECT_THROW(v.cell(3, 0, 0), InternalError);
}

}  // namespace
}  // namespace echo4d::grid
