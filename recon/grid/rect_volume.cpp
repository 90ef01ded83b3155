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
#include "recon/grid/vti_arrays.h"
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

// Exactly `count` whitespace-separated numbers, or an InputError naming the attribute.
std::vector<double> numbers_of(const fs::path& path, const std::string& name,
                               const std::string& text, std::size_t count, bool integers) {
  std::istringstream in(text);
  std::vector<double> v;
  for (std::string word; in >> word;) {
    char* end = nullptr;
    const double x = std::strtod(word.c_str(), &end);
    if (*end != '\0' || !std::isfinite(x) || (integers && x != std::floor(x)))
      throw InputError(path.string() + ": " + name + "=\"" + text + "\" is not " +
                       std::to_string(count) + (integers ? " integers" : " finite numbers"));
    v.push_back(x);
  }
  if (v.size() != count)
    throw InputError(path.string() + ": " + name + "=\"" + text + "\" is not " +
                     std::to_string(count) + (integers ? " integers" : " finite numbers"));
  return v;
}

// What VTK's reader would take on trust, checked from the XML before it allocates anything: the
// WholeExtent against the volume budget (a 500-byte file could claim gigabytes), Origin and
// Spacing that parse (VTK silently uses 0 and 1 for garbage), and one Piece covering the whole
// extent (VTK leaves the samples outside smaller pieces uninitialised).
// XML elements nested deeper than VTK ImageData ever needs (VTKFile > ImageData > Piece >
// PointData > DataArray, plus information keys) are refused: VTK's parser recursed and crashed
// on 200,000 levels. The whole file is scanned up to any appended binary data (one pass, no
// allocation), since padding could push the nesting past any fixed window.
// Streams the file's characters to `visit` up to (not into) any appended binary data, one pass
// without holding the file: what the XML checks below share. Returns the offset of
// "<AppendedData", if the file has it.
template <typename Visit>
std::optional<std::uint64_t> scan_xml_text(const fs::path& path, Visit&& visit) {
  std::ifstream in(path, std::ios::binary);
  std::vector<char> chunk(1 << 16);
  const std::string appended = "<AppendedData";
  std::size_t matched = 0;  // how much of "<AppendedData" the last characters match
  std::uint64_t offset = 0;
  while (in) {
    in.read(chunk.data(), static_cast<std::streamsize>(chunk.size()));
    const std::streamsize got = in.gcount();
    for (std::streamsize i = 0; i < got; ++i, ++offset) {
      const char c = chunk[static_cast<std::size_t>(i)];
      matched = c == appended[matched] ? matched + 1 : (c == '<' ? 1 : 0);
      // Binary data follows: not XML any more.
      if (matched == appended.size()) return offset + 1 - appended.size();
      visit(c);
    }
  }
  return std::nullopt;
}

void check_nesting_depth(const fs::path& path) {
  constexpr int kMaxDepth = 64;
  int depth = 0;
  char previous = 0;  // the character before the current one, across chunks
  bool in_tag = false, closing = false, special = false;
  scan_xml_text(path, [&](char c) {
    if (!in_tag && c == '<') {
      in_tag = true;
      closing = special = false;
    } else if (in_tag && previous == '<') {
      closing = c == '/';
      special = c == '?' || c == '!';  // declarations, comments: no depth
      if (!closing && !special && ++depth > kMaxDepth)
        throw InputError(path.string() + ": XML elements nested more than " +
                         std::to_string(kMaxDepth) + " deep (not VTK ImageData)");
    } else if (in_tag && c == '>') {
      in_tag = false;
      if (closing)
        --depth;
      else if (!special && previous == '/')
        --depth;  // <Empty/>
    }
    previous = c;
  });
}

// The data bytes a VTK binary block header declares: one word (the byte count) when
// uncompressed, else [blocks, block size, last block size, ...]; words of `word_bytes` bytes in
// the file's byte order. Nothing if `header` is too short to tell.
std::optional<std::uint64_t> declared_bytes(const std::vector<unsigned char>& header,
                                            std::size_t word_bytes, bool compressed,
                                            bool big_endian) {
  const std::vector<std::uint64_t> w =
      vti_header_words(header, word_bytes, compressed ? 3 : 1, big_endian);
  if (w.size() < (compressed ? 3u : 1u)) return std::nullopt;
  if (!compressed) return w[0];
  return w[0] == 0 ? 0 : (w[0] - 1) * w[1] + (w[2] ? w[2] : w[1]);
}

// VTK's reader takes as many values of an array as the extent needs and ignores the rest (or
// fails with a message about the piece when there are fewer): a file with more values than
// samples was read as if it were right. Every ASCII array's values are counted, and every
// binary array's byte count (inline, or appended raw or base64) read from its header, against
// the extent's points (PointData) or cells (CellData) times the array's components.
void check_array_lengths(const fs::path& path, const std::string& extent, std::size_t points,
                         std::size_t cells) {
  struct Array {
    std::string name, format;
    std::size_t expected = 0, value_bytes = 0, section = 0;  // section 1: points, 2: cells
    std::uint64_t offset = 0;                                // appended: into the data
  };
  enum class Mode { text, tag, ascii, binary } mode = Mode::text;
  std::string tag, base64;
  std::size_t header_bytes = 4, section = 0, values = 0;
  bool compressed = false, big_endian = false, in_value = false;
  Array array;
  std::vector<Array> appended;
  const auto fail = [&](const Array& a, const std::string& holds) {
    throw InputError(path.string() + ": DataArray '" + a.name + "' (" + a.format + ") holds " +
                     holds + ", but the extent " + extent + " needs " + std::to_string(a.expected) +
                     " values (" + std::to_string(a.section == 1 ? points : cells) + " " +
                     (a.section == 1 ? "points" : "cells") + " times its components)");
  };
  const auto check_declared = [&](const Array& a, const std::vector<unsigned char>& header) {
    if (a.value_bytes == 0) return;  // a type not checked here
    const auto bytes = declared_bytes(header, header_bytes, compressed, big_endian);
    if (bytes && *bytes != a.expected * a.value_bytes)
      fail(a, std::to_string(*bytes) + " bytes, " + std::to_string(*bytes / a.value_bytes) +
                  " values");
  };
  const auto end_of_array = [&] {
    if (mode == Mode::ascii && values != array.expected)
      fail(array, std::to_string(values) + " values");
    if (mode == Mode::binary)
      check_declared(array, decode_base64_prefix(base64, 3 * sizeof(std::uint64_t)));
  };
  const auto end_of_tag = [&] {
    mode = Mode::text;  // unless an inline array's values follow
    const bool self_closing = !tag.empty() && tag.back() == '/';
    const auto starts = [&](const char* word) { return tag.rfind(word, 0) == 0; };
    if (starts("VTKFile")) {
      compressed = !xml_attribute(tag, "compressor").value_or("").empty();
      header_bytes = xml_attribute(tag, "header_type").value_or("UInt32") == "UInt64" ? 8 : 4;
      big_endian = xml_attribute(tag, "byte_order").value_or("") == "BigEndian";
    } else if ((starts("PointData") || starts("CellData")) && !self_closing) {
      section = starts("PointData") ? 1 : 2;
    } else if (starts("/PointData") || starts("/CellData")) {
      section = 0;
    } else if (starts("DataArray") && section != 0) {
      array.name = xml_attribute(tag, "Name").value_or("");
      array.format = xml_attribute(tag, "format").value_or("");
      const std::size_t components = static_cast<std::size_t>(
          std::max(1L, std::strtol(xml_attribute(tag, "NumberOfComponents").value_or("1").c_str(),
                                   nullptr, 10)));
      array.section = section;
      array.expected = (section == 1 ? points : cells) * components;
      array.value_bytes = vtk_type_bytes(xml_attribute(tag, "type").value_or(""));
      values = 0;
      in_value = false;
      base64.clear();
      if (array.format == "appended") {
        array.offset =
            std::strtoull(xml_attribute(tag, "offset").value_or("0").c_str(), nullptr, 10);
        appended.push_back(array);
      } else if (!self_closing) {
        if (array.format == "ascii") mode = Mode::ascii;
        if (array.format == "binary") mode = Mode::binary;
      }
    }
  };
  const std::optional<std::uint64_t> appended_at = scan_xml_text(path, [&](char c) {
    if (mode == Mode::tag) {
      if (c == '>')
        end_of_tag();
      else if (tag.size() < (1 << 16)) {
        tag += c;
      }
      return;
    }
    if (c == '<') {
      end_of_array();
      mode = Mode::tag;
      tag.clear();
      return;
    }
    const bool space = c == ' ' || c == '\n' || c == '\t' || c == '\r';
    if (mode == Mode::ascii) {
      if (!space && !in_value) ++values;
      in_value = !space;
    } else if (mode == Mode::binary && !space && base64.size() < 64) {
      base64 += c;
    }
  });
  if (appended.empty() || !appended_at) return;
  // <AppendedData encoding="raw|base64"> then white space, '_', and the arrays at their offsets.
  std::ifstream in(path, std::ios::binary);
  const auto read_at = [&](std::uint64_t at, std::size_t n) {
    std::string bytes(n, '\0');
    in.clear();
    in.seekg(static_cast<std::streamoff>(at));
    in.read(bytes.data(), static_cast<std::streamsize>(n));
    bytes.resize(static_cast<std::size_t>(in.gcount()));
    return bytes;
  };
  const std::string head = read_at(*appended_at, 4096);
  const std::size_t close = head.find('>'), marker = head.find('_', close);
  if (close == std::string::npos || marker == std::string::npos) return;  // VTK reports it
  const bool raw = xml_attribute(head.substr(0, close), "encoding").value_or("") == "raw";
  const std::uint64_t data = *appended_at + marker + 1;
  for (const Array& a : appended) {
    const std::string bytes = read_at(data + a.offset, 64);
    check_declared(a, raw ? std::vector<unsigned char>(bytes.begin(), bytes.end())
                          : decode_base64_prefix(bytes, 3 * sizeof(std::uint64_t)));
  }
}

void prescan_vti(const fs::path& path) {
  check_nesting_depth(path);
  std::ifstream in(path, std::ios::binary);
  std::string head(1 << 20, '\0');
  in.read(head.data(), static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<std::size_t>(in.gcount()));
  // The header ends where binary appended data starts; nothing after it is looked at.
  head = head.substr(0, head.find("<AppendedData"));
  const std::size_t image = head.find("<ImageData");
  if (image == std::string::npos) return;  // not ImageData: VTK's reader says so
  const std::string tag = head.substr(image, head.find('>', image) - image);
  const auto whole_text = xml_attribute(tag, "WholeExtent");
  if (!whole_text) throw InputError(path.string() + ": <ImageData> has no WholeExtent");
  const std::vector<double> whole = numbers_of(path, "WholeExtent", *whole_text, 6, true);
  for (int a = 0; a < 3; ++a)
    if (!(whole[2 * a] <= whole[2 * a + 1]) || std::fabs(whole[2 * a]) > 1e9 ||
        std::fabs(whole[2 * a + 1]) > 1e9)
      throw InputError(path.string() + ": WholeExtent=\"" + *whole_text +
                       "\" is empty or out of range");
  for (const char* name : {"Origin", "Spacing"})
    if (const auto text = xml_attribute(tag, name)) numbers_of(path, name, *text, 3, false);
  check_volume_size(path.string(), static_cast<std::size_t>(whole[1] - whole[0] + 1),
                    static_cast<std::size_t>(whole[3] - whole[2] + 1),
                    static_cast<std::size_t>(whole[5] - whole[4] + 1), 2, sizeof(double));
  int pieces = 0;
  for (std::size_t at = head.find("<Piece", image); at != std::string::npos;
       at = head.find("<Piece", at + 1)) {
    ++pieces;
    const std::string piece = head.substr(at, head.find('>', at) - at);
    const auto extent = xml_attribute(piece, "Extent");
    if (!extent || numbers_of(path, "Piece Extent", *extent, 6, true) != whole)
      throw InputError(path.string() + ": a Piece's Extent (" + extent.value_or("none") +
                       ") is not the WholeExtent (" + *whole_text +
                       "): echo4d reads ImageData stored as one piece");
  }
  if (pieces > 1)
    throw InputError(path.string() + ": " + std::to_string(pieces) +
                     " pieces: echo4d reads ImageData stored as one piece");
  std::size_t points = 1, cells = 1;
  for (int a = 0; a < 3; ++a) {
    const auto n = static_cast<std::size_t>(whole[2 * a + 1] - whole[2 * a] + 1);
    points *= n;
    cells *= std::max<std::size_t>(n - 1, 1);
  }
  // The exact counts first (their message says what the array holds and needs), then the
  // claims that would make VTK allocate beyond the file (block counts and sizes, components).
  check_array_lengths(path, *whole_text, points, cells);
  check_vti_arrays(path, head, points);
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
