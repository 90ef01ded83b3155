#include "recon/grid/vti_arrays.h"

#include <vtkBase64Utilities.h>

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <fstream>
#include <vector>

#include "recon/grid/limits.h"
#include "render/util/error.h"

namespace echo4d::grid {

namespace fs = std::filesystem;

std::optional<std::string> xml_attribute(const std::string& tag, const std::string& name) {
  const std::string key = " " + name + "=\"";
  const std::size_t at = tag.find(key);
  if (at == std::string::npos) return std::nullopt;
  const std::size_t begin = at + key.size(), end = tag.find('"', begin);
  if (end == std::string::npos) return std::nullopt;
  return tag.substr(begin, end - begin);
}

std::size_t vtk_type_bytes(const std::string& type) {
  if (type == "Int8" || type == "UInt8") return 1;
  if (type == "Int16" || type == "UInt16") return 2;
  if (type == "Int32" || type == "UInt32" || type == "Float32") return 4;
  if (type == "Int64" || type == "UInt64" || type == "Float64") return 8;
  return 0;
}

std::vector<std::uint64_t> vti_header_words(const std::vector<unsigned char>& bytes,
                                            std::size_t word_size, std::size_t count,
                                            bool big_endian) {
  std::vector<std::uint64_t> words;
  for (std::size_t w = 0; w < count && (w + 1) * word_size <= bytes.size(); ++w) {
    std::uint64_t v = 0;
    for (std::size_t b = 0; b < word_size; ++b) {
      const std::size_t at = w * word_size + (big_endian ? b : word_size - 1 - b);
      v = (v << 8) | bytes[at];
    }
    words.push_back(v);
  }
  return words;
}

std::vector<unsigned char> decode_base64_prefix(const std::string& text, std::size_t bytes) {
  std::string chars;
  for (char c : text) {
    if (std::isspace(static_cast<unsigned char>(c))) continue;
    chars += c;
    if (chars.size() >= (bytes + 2) / 3 * 4) break;
  }
  std::vector<unsigned char> out(chars.size());
  out.resize(vtkBase64Utilities::DecodeSafely(reinterpret_cast<const unsigned char*>(chars.data()),
                                              chars.size(), out.data(), out.size()));
  return out;
}

namespace {

// A non-negative integer attribute, or `fallback` when absent; InputError if not a number.
std::size_t count_attribute(const fs::path& path, const std::string& tag, const char* name,
                            std::size_t fallback) {
  const auto text = xml_attribute(tag, name);
  if (!text) return fallback;
  if (text->empty() || text->size() > 18 ||
      !std::all_of(text->begin(), text->end(), [](unsigned char c) { return std::isdigit(c); }))
    throw InputError(path.string() + ": a DataArray's " + name + "=\"" + *text +
                     "\" is not a count");
  return std::stoull(*text);
}

// The binary data of the file: where the appended data starts (after "<AppendedData ...>" and
// its '_' marker), and the file's length.
struct Appended {
  std::uintmax_t start = 0;  // 0: none
  std::uintmax_t file_size = 0;
  bool base64 = false;
};

Appended find_appended(const fs::path& path, const std::string& xml) {
  Appended a;
  std::error_code ec;
  a.file_size = fs::file_size(path, ec);
  // `xml` ends where "<AppendedData" starts when the file has it within the scanned head.
  std::ifstream in(path, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(xml.size()));
  std::string tag;
  for (char c; tag.size() < 4096 && in.get(c) && c != '>';) tag += c;
  if (tag.rfind("<AppendedData", 0) != 0) return a;
  a.base64 = xml_attribute(tag, "encoding").value_or("") == "base64";
  // As VTK's reader finds it: the first character after the tag that is not white space is the
  // '_' marker, whatever it is, and the data start after it. Anything but '_' there is refused:
  // VTK would read every array from the wrong place.
  char c = 0;
  while (in.get(c) && std::isspace(static_cast<unsigned char>(c))) {
  }
  if (!in || c != '_')
    throw InputError(path.string() +
                     ": <AppendedData> does not start with '_' (the marker "
                     "before the binary data)");
  a.start = static_cast<std::uintmax_t>(in.tellg());
  return a;
}

}  // namespace

void check_vti_arrays(const fs::path& path, const std::string& xml, std::size_t points) {
  const std::size_t file_start = xml.find("<VTKFile");
  if (file_start == std::string::npos) return;  // VTK's reader says what it is not
  const std::string file_tag = xml.substr(file_start, xml.find('>', file_start) - file_start);
  const std::size_t word =
      xml_attribute(file_tag, "header_type").value_or("UInt32") == "UInt64" ? 8 : 4;
  const bool compressed = !xml_attribute(file_tag, "compressor").value_or("").empty();
  const bool big_endian = xml_attribute(file_tag, "byte_order").value_or("") == "BigEndian";
  const Appended appended = find_appended(path, xml);
  const std::string where = path.string() + ": a DataArray";

  for (std::size_t at = xml.find("<DataArray"); at != std::string::npos;
       at = xml.find("<DataArray", at + 1)) {
    const std::size_t tag_end = xml.find('>', at);
    const std::string tag = xml.substr(at, tag_end - at);
    const std::size_t components = count_attribute(path, tag, "NumberOfComponents", 1);
    const std::size_t tuples = count_attribute(path, tag, "NumberOfTuples", points);
    if (components == 0) throw InputError(where + " has NumberOfComponents=\"0\"");
    // 8 bytes for a type not sized here: VTK refuses it later, and no claim is too small.
    const std::size_t sized = vtk_type_bytes(xml_attribute(tag, "type").value_or(""));
    const std::size_t item = sized ? sized : 8;
    check_volume_size(where + " of " + std::to_string(tuples) + " tuples of " +
                          std::to_string(components) + " components",
                      tuples, components, 1, 1, item);
    // In long double, like check_volume_size: the product cannot overflow.
    const long double array_bytes = static_cast<long double>(tuples) * components * item;

    const std::string format = xml_attribute(tag, "format").value_or("ascii");
    std::vector<unsigned char> header;
    const std::size_t header_words = compressed ? 3 : 1;
    if (format == "binary" && tag_end != std::string::npos) {
      header = decode_base64_prefix(xml.substr(tag_end + 1, 64), header_words * word);
    } else if (format == "appended" && appended.start > 0) {
      const std::uintmax_t offset = count_attribute(path, tag, "offset", 0);
      if (offset >= appended.file_size - appended.start)
        throw InputError(where + "'s offset=\"" + std::to_string(offset) +
                         "\" lies beyond the end of the file");
      std::ifstream in(path, std::ios::binary);
      in.seekg(static_cast<std::streamoff>(appended.start + offset));
      std::string raw(appended.base64 ? 64 : header_words * word, '\0');
      in.read(raw.data(), static_cast<std::streamsize>(raw.size()));
      raw.resize(static_cast<std::size_t>(in.gcount()));
      header = appended.base64 ? decode_base64_prefix(raw, header_words * word)
                               : std::vector<unsigned char>(raw.begin(), raw.end());
    } else {
      continue;  // ascii: VTK reads the values it needs
    }
    const std::vector<std::uint64_t> w = vti_header_words(header, word, header_words, big_endian);
    if (w.size() < header_words) continue;  // too short: VTK's reader reports the truncation
    const long double file_size = static_cast<long double>(appended.file_size);
    if (!compressed) {
      if (static_cast<long double>(w[0]) > array_bytes ||
          static_cast<long double>(w[0]) > file_size)
        throw InputError(where + "'s header claims " + std::to_string(w[0]) +
                         " bytes, more than the array or the file holds");
      continue;
    }
    const std::uint64_t blocks = w[0], block_size = w[1], last_size = w[2];
    const long double uncompressed =
        blocks == 0 ? 0.0L
                    : static_cast<long double>(blocks - 1) * block_size +
                          static_cast<long double>(last_size ? last_size : block_size);
    // Each block's compressed size is a header word in the file; VTK allocates for the block
    // count, then for a block, before it reads either.
    if (static_cast<long double>(blocks) * word > file_size ||
        static_cast<long double>(block_size) > std::max<long double>(array_bytes, 1 << 20) ||
        static_cast<long double>(last_size) > static_cast<long double>(block_size) ||
        uncompressed > array_bytes)
      throw InputError(where + "'s compression header (" + std::to_string(blocks) + " blocks of " +
                       std::to_string(block_size) +
                       " bytes) does not fit the file or the array's extent");
  }
}

}  // namespace echo4d::grid
