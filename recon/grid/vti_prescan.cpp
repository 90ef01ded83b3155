#include "recon/grid/vti_prescan.h"

#include <vtkBase64Utilities.h>
#include <vtkCallbackCommand.h>
#include <vtkCommand.h>
#include <vtkNew.h>
#include <vtkXMLDataElement.h>
#include <vtkXMLDataParser.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <sstream>

#include "recon/grid/limits.h"
#include "recon/grid/vtk_messages.h"
#include "render/util/error.h"

namespace echo4d::grid {

namespace fs = std::filesystem;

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
  std::vector<unsigned char> out;
  for (std::size_t at = 0; out.size() < bytes && at + 4 <= text.size(); at += 4) {
    const auto c = [&](std::size_t i) { return static_cast<unsigned char>(text[at + i]); };
    unsigned char triplet[3];
    const int got = vtkBase64Utilities::DecodeTriplet(c(0), c(1), c(2), c(3), &triplet[0],
                                                      &triplet[1], &triplet[2]);
    out.insert(out.end(), triplet, triplet + std::max(got, 0));
    if (got < 3) break;
  }
  if (out.size() > bytes) out.resize(bytes);
  return out;
}

namespace {

// Streams the file's characters to `visit` up to (not into) any appended binary data, one pass
// without holding the file.
template <typename Visit>
void scan_xml_text(const fs::path& path, Visit&& visit) {
  std::ifstream in(path, std::ios::binary);
  std::vector<char> chunk(1 << 16);
  const std::string appended = "<AppendedData";
  std::size_t matched = 0;  // how much of "<AppendedData" the last characters match
  while (in) {
    in.read(chunk.data(), static_cast<std::streamsize>(chunk.size()));
    const std::streamsize got = in.gcount();
    for (std::streamsize i = 0; i < got; ++i) {
      const char c = chunk[static_cast<std::size_t>(i)];
      matched = c == appended[matched] ? matched + 1 : (c == '<' ? 1 : 0);
      if (matched == appended.size()) return;  // binary data follows: not XML any more
      visit(c);
    }
  }
}

// XML elements nested deeper than VTK ImageData ever needs (VTKFile > ImageData > Piece >
// PointData > DataArray, plus information keys) are refused before any XML parser sees them:
// VTK's recursed and crashed on 200,000 levels. The whole XML is scanned (one pass, no
// allocation), since padding could push the nesting past any fixed window.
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

// Exactly `count` whitespace-separated numbers, or an InputError naming the attribute.
std::vector<double> numbers_of(const fs::path& path, const std::string& name,
                               const std::string& text, std::size_t count, bool integers) {
  std::istringstream in(text);
  std::vector<double> v;
  const auto refuse = [&] {
    throw InputError(path.string() + ": " + name + "=\"" + text + "\" is not " +
                     std::to_string(count) + (integers ? " integers" : " finite numbers"));
  };
  for (std::string word; in >> word;) {
    char* end = nullptr;
    const double x = std::strtod(word.c_str(), &end);
    if (*end != '\0' || !std::isfinite(x) || (integers && x != std::floor(x))) refuse();
    v.push_back(x);
  }
  if (v.size() != count) refuse();
  return v;
}

// White space as VTK's XML classes test it (their IsSpace: isspace), which decides where inline
// and appended data start.
bool is_space(char c) {
  return std::isspace(static_cast<unsigned char>(c)) != 0;
}

std::string attribute(vtkXMLDataElement* e, const char* name) {
  const char* value = e->GetAttribute(name);
  return value ? value : "";
}

// A non-negative integer attribute, or `fallback` when absent; InputError if not a count. Only
// digits are accepted, so a value accepted here is the value VTK's stream parsing reads.
std::uint64_t count_attribute(const fs::path& path, vtkXMLDataElement* e, const char* name,
                              std::uint64_t fallback) {
  const char* value = e->GetAttribute(name);
  if (!value) return fallback;
  const std::string text = value;
  if (text.empty() || text.size() > 18 ||
      !std::all_of(text.begin(), text.end(), [](unsigned char c) { return std::isdigit(c); }))
    throw InputError(path.string() + ": a DataArray's " + name + "=\"" + text +
                     "\" is not a count");
  return std::stoull(text);
}

// The file, as VTK's reader will read it: parsed by VTK's own XML parser (up to the appended
// data, which it does not parse), with the attributes of <VTKFile> that decide how every binary
// header is read.
class VtiFile {
 public:
  explicit VtiFile(const fs::path& path) : path_(path), stream_(path, std::ios::binary) {
    std::error_code ec;
    size_ = fs::file_size(path, ec);
    vtkNew<vtkCallbackCommand> on_message;
    on_message->SetClientData(&parser_messages_);
    on_message->SetCallback([](vtkObject*, unsigned long event, void* client, void* data) {
      auto* text = static_cast<std::string*>(client);
      if (event == vtkCommand::ErrorEvent && data && text->empty())
        *text = vtk_message_line(static_cast<const char*>(data));
    });
    parser_->AddObserver(vtkCommand::ErrorEvent, on_message);
    parser_->AddObserver(vtkCommand::WarningEvent, on_message);  // e.g. the '_' marker
    parser_->SetStream(&stream_);
    parser_->SetIgnoreCharacterData(1);  // the data is read below, in bounded pieces
    if (!parser_->Parse() || !parser_->GetRootElement()) return;
    root_ = parser_->GetRootElement();
    word_ = attribute(root_, "header_type") == "UInt64" ? 8 : 4;
    big_endian_ = attribute(root_, "byte_order") == "BigEndian";
    if (const char* compressor = root_->GetAttribute("compressor")) {
      const std::string name = compressor;
      if (name != "vtkZLibDataCompressor" && name != "vtkLZ4DataCompressor" &&
          name != "vtkLZMADataCompressor")
        throw InputError(path.string() + ": compressor=\"" + name +
                         "\" is not a compressor VTK has (vtkZLibDataCompressor, "
                         "vtkLZ4DataCompressor, vtkLZMADataCompressor)");
      compressed_ = true;
    }
    if (vtkXMLDataElement* appended = root_->FindNestedElementWithName("AppendedData")) {
      appended_ = parser_->GetAppendedDataPosition();
      // VTK decodes base64 unless the encoding is exactly "raw".
      appended_base64_ = attribute(appended, "encoding") != "raw";
      // VTK takes the first character after the tag that is not white space for the '_' marker,
      // whatever it is, and would read every array from the wrong place.
      if (appended_ <= 0 || read_at(static_cast<std::uint64_t>(appended_) - 1, 1) != "_")
        throw InputError(path.string() +
                         ": <AppendedData> does not start with '_' (the marker before the "
                         "binary data)");
    }
  }

  // Null when VTK's parser refused the XML (its reader will then say why).
  vtkXMLDataElement* root() const { return root_; }
  const fs::path& path() const { return path_; }
  std::uintmax_t size() const { return size_; }
  std::size_t word() const { return word_; }
  bool compressed() const { return compressed_; }
  bool big_endian() const { return big_endian_; }
  bool has_appended() const { return appended_ > 0; }
  std::uint64_t appended_position() const { return static_cast<std::uint64_t>(appended_); }
  bool appended_base64() const { return appended_base64_; }

  // Up to `n` bytes of the file from `at`.
  std::string read_at(std::uint64_t at, std::size_t n) {
    std::string bytes(n, '\0');
    stream_.clear();
    stream_.seekg(static_cast<std::streamoff>(at));
    stream_.read(bytes.data(), static_cast<std::streamsize>(n));
    bytes.resize(static_cast<std::size_t>(std::max<std::streamsize>(stream_.gcount(), 0)));
    return bytes;
  }

  // Where an element's inline data starts, as VTK's reader finds it: after the first '>' from
  // the element's start and any white space.
  std::uint64_t inline_position(vtkXMLDataElement* e) {
    stream_.clear();
    stream_.seekg(static_cast<std::streamoff>(e->GetXMLByteIndex()));
    char c = 0;
    while (stream_.get(c) && c != '>') {
    }
    while (stream_.get(c) && is_space(c)) {
    }
    stream_.clear();
    return static_cast<std::uint64_t>(stream_.tellg()) - 1;
  }

  // The whitespace-separated words of an element's inline text, counted up to the next '<'.
  std::uint64_t count_inline_words(vtkXMLDataElement* e) {
    stream_.clear();
    stream_.seekg(static_cast<std::streamoff>(inline_position(e)));
    std::uint64_t words = 0;
    bool in_word = false;
    for (char c = 0; stream_.get(c) && c != '<';) {
      const bool space = is_space(c);
      if (!space && !in_word) ++words;
      in_word = !space;
    }
    return words;
  }

  // The first `n` bytes a header at `at` holds (raw or base64), fewer at the end of the file.
  std::vector<unsigned char> header_at(std::uint64_t at, std::size_t n, bool base64) {
    if (!base64) {
      const std::string raw = read_at(at, n);
      return {raw.begin(), raw.end()};
    }
    return decode_base64_prefix(read_at(at, (n + 2) / 3 * 4), n);
  }

 private:
  fs::path path_;
  std::ifstream stream_;
  std::uintmax_t size_ = 0;
  vtkNew<vtkXMLDataParser> parser_;
  std::string parser_messages_;
  vtkXMLDataElement* root_ = nullptr;
  std::size_t word_ = 4;
  bool compressed_ = false, big_endian_ = false, appended_base64_ = true;
  vtkTypeInt64 appended_ = 0;
};

struct Extent {
  std::string text;
  std::uint64_t points = 1, cells = 1;
};

// One DataArray's claims checked against the extent (PointData, CellData) or the budget (field
// data), then its binary header against the array and the file, read where VTK will read it.
void check_array(VtiFile& file, vtkXMLDataElement* e, const std::string& section,
                 const Extent& extent) {
  const fs::path& path = file.path();
  const std::string where = path.string() + ": a DataArray";
  const std::string name = attribute(e, "Name"), format = attribute(e, "format");
  const std::uint64_t components = count_attribute(path, e, "NumberOfComponents", 1);
  if (components == 0) throw InputError(where + " has NumberOfComponents=\"0\"");
  const bool on_points = section == "PointData", on_cells = section == "CellData";
  const bool counted = on_points || on_cells;
  const std::uint64_t tuples = on_points ? extent.points
                               : on_cells
                                   ? extent.cells
                                   : count_attribute(path, e, "NumberOfTuples", extent.points);
  // 8 bytes for a type not sized here: VTK refuses it later, and no claim is too small.
  const std::size_t sized = vtk_type_bytes(attribute(e, "type"));
  const std::size_t item = sized ? sized : 8;
  check_volume_size(where + " of " + std::to_string(tuples) + " tuples of " +
                        std::to_string(components) + " components",
                    tuples, components, 1, 1, item);
  const std::uint64_t expected = tuples * components;  // within the budget: no overflow
  const std::uint64_t array_bytes = expected * item;
  const auto refuse_count = [&](const std::string& holds) {
    throw InputError(path.string() + ": DataArray '" + name + "' (" + format + ") holds " + holds +
                     ", but the extent " + extent.text + " needs " + std::to_string(expected) +
                     " values (" + std::to_string(tuples) + " " + (on_points ? "points" : "cells") +
                     " times its components)");
  };

  // Where VTK's reader takes the data from (vtkXMLDataReader::ReadArrayValues): appended data
  // when the array has an `offset`, whatever its format says; else inline, base64 binary when
  // the format is exactly "binary", ASCII otherwise.
  std::uint64_t at = 0;
  bool base64 = true;
  if (e->GetAttribute("offset")) {
    if (!file.has_appended())
      throw InputError(where + " '" + name + "' has an offset, but the file has no <AppendedData>");
    const std::uint64_t offset = count_attribute(path, e, "offset", 0);
    if (offset >= file.size() - std::min<std::uint64_t>(file.size(), file.appended_position()))
      throw InputError(where + "'s offset=\"" + std::to_string(offset) +
                       "\" lies beyond the end of the file");
    at = file.appended_position() + offset;
    base64 = file.appended_base64();
  } else if (format == "binary") {
    at = file.inline_position(e);
  } else {
    // VTK takes as many values as the extent needs and ignores the rest.
    if (counted) {
      const std::uint64_t words = file.count_inline_words(e);
      if (words != expected) refuse_count(std::to_string(words) + " values");
    }
    return;
  }

  const std::size_t word = file.word();
  const std::size_t standard = file.compressed() ? 3 : 1;
  const std::vector<std::uint64_t> w = vti_header_words(file.header_at(at, standard * word, base64),
                                                        word, standard, file.big_endian());
  if (w.size() < standard) return;  // too short: VTK's reader reports the truncation
  const long double file_size = static_cast<long double>(file.size());
  if (!file.compressed()) {
    if (counted && sized && w[0] != array_bytes)
      refuse_count(std::to_string(w[0]) + " bytes, " + std::to_string(w[0] / sized) + " values");
    if (static_cast<long double>(w[0]) > static_cast<long double>(array_bytes) ||
        static_cast<long double>(w[0]) > file_size)
      throw InputError(where + "'s header claims " + std::to_string(w[0]) +
                       " bytes, more than the array or the file holds");
    return;
  }
  const std::uint64_t blocks = w[0], block_size = w[1], last_size = w[2];
  const long double uncompressed =
      blocks == 0 ? 0.0L
                  : static_cast<long double>(blocks - 1) * block_size +
                        static_cast<long double>(last_size ? last_size : block_size);
  if (counted && sized && uncompressed != static_cast<long double>(array_bytes)) {
    // In long double: a fuzzed header's total can exceed 64 bits.
    char holds[96];
    std::snprintf(holds, sizeof holds, "%.0Lf bytes, %.0Lf values", uncompressed,
                  std::floor(uncompressed / sized));
    refuse_count(holds);
  }
  // VTK allocates for the block count, then for each block (its uncompressed size and its
  // compressed size), before it reads any of them.
  if (static_cast<long double>(blocks) * word > file_size ||
      static_cast<long double>(block_size) >
          std::max<long double>(static_cast<long double>(array_bytes), 1 << 20) ||
      static_cast<long double>(last_size) > static_cast<long double>(block_size) ||
      uncompressed > static_cast<long double>(array_bytes))
    throw InputError(where + "'s compression header (" + std::to_string(blocks) + " blocks of " +
                     std::to_string(block_size) +
                     " bytes) does not fit the file or the array's extent");
  const std::vector<std::uint64_t> sizes =
      vti_header_words(file.header_at(at, (standard + blocks) * word, base64), word,
                       standard + blocks, file.big_endian());
  for (std::size_t b = standard; b < sizes.size(); ++b)
    if (static_cast<long double>(sizes[b]) > file_size)
      throw InputError(where + "'s compression header gives block " + std::to_string(b - standard) +
                       " a compressed size of " + std::to_string(sizes[b]) +
                       " bytes, more than the file holds");
}

void check_arrays(VtiFile& file, vtkXMLDataElement* e, const Extent& extent) {
  for (int n = 0; n < e->GetNumberOfNestedElements(); ++n) {
    vtkXMLDataElement* child = e->GetNestedElement(n);
    if (std::string(child->GetName() ? child->GetName() : "") == "DataArray")
      check_array(file, child, e->GetName() ? e->GetName() : "", extent);
    else
      check_arrays(file, child, extent);
  }
}

}  // namespace

void prescan_vti(const fs::path& path) {
  check_nesting_depth(path);
  VtiFile file(path);
  vtkXMLDataElement* root = file.root();
  if (!root) return;  // VTK's parser refused it: its reader says why
  vtkXMLDataElement* image = root->FindNestedElementWithName("ImageData");
  if (!image) return;  // not ImageData: VTK's reader says so
  const char* whole_text = image->GetAttribute("WholeExtent");
  if (!whole_text) throw InputError(path.string() + ": <ImageData> has no WholeExtent");
  const std::vector<double> whole = numbers_of(path, "WholeExtent", whole_text, 6, true);
  for (int a = 0; a < 3; ++a)
    if (!(whole[2 * a] <= whole[2 * a + 1]) || std::fabs(whole[2 * a]) > 1e9 ||
        std::fabs(whole[2 * a + 1]) > 1e9)
      throw InputError(path.string() + ": WholeExtent=\"" + whole_text +
                       "\" is empty or out of range");
  for (const auto& [name, count] :
       {std::pair<const char*, std::size_t>{"Origin", 3}, {"Spacing", 3}, {"Direction", 9}})
    if (const char* text = image->GetAttribute(name)) numbers_of(path, name, text, count, false);
  check_volume_size(path.string(), static_cast<std::size_t>(whole[1] - whole[0] + 1),
                    static_cast<std::size_t>(whole[3] - whole[2] + 1),
                    static_cast<std::size_t>(whole[5] - whole[4] + 1), 2, sizeof(double));
  int pieces = 0;
  for (int n = 0; n < image->GetNumberOfNestedElements(); ++n) {
    vtkXMLDataElement* piece = image->GetNestedElement(n);
    if (std::string(piece->GetName() ? piece->GetName() : "") != "Piece") continue;
    ++pieces;
    const char* extent = piece->GetAttribute("Extent");
    if (!extent || numbers_of(path, "Piece Extent", extent, 6, true) != whole)
      throw InputError(path.string() + ": a Piece's Extent (" + (extent ? extent : "none") +
                       ") is not the WholeExtent (" + whole_text +
                       "): echo4d reads ImageData stored as one piece");
  }
  if (pieces > 1)
    throw InputError(path.string() + ": " + std::to_string(pieces) +
                     " pieces: echo4d reads ImageData stored as one piece");
  Extent extent{whole_text};
  for (int a = 0; a < 3; ++a) {
    const auto n = static_cast<std::uint64_t>(whole[2 * a + 1] - whole[2 * a] + 1);
    extent.points *= n;
    extent.cells *= std::max<std::uint64_t>(n - 1, 1);
  }
  check_arrays(file, root, extent);
}

}  // namespace echo4d::grid
