#include "recon/grid/nrrd_io.h"

#include <zlib.h>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <numbers>
#include <span>
#include <sstream>
#include <type_traits>

#include "recon/grid/limits.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"

namespace echo4d::grid {
namespace fs = std::filesystem;

namespace {

constexpr const char* kCoverageFieldName = "coverage";
constexpr std::size_t kMaxHeaderBytes = 1 << 16;
constexpr double kDegPerRad = 180.0 / std::numbers::pi;

// Shortest decimal text that reads back to the same double.
std::string number_text(double v) {
  char buf[64];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  ECHO4D_CHECK(ec == std::errc());
  return std::string(buf, end);
}

const char* native_endian_name() {
  return std::endian::native == std::endian::little ? "little" : "big";
}

std::string header_text(const CylindricalGrid& g, const std::string& type,
                        const std::string& fields, int field_axis, int phase,
                        NrrdEncoding encoding) {
  const double dphi_deg = 360.0 / g.nphi, phi0_deg = g.phi0 * kDegPerRad;
  const bool lead = field_axis > 1;
  std::ostringstream h;
  h << "NRRD0004\n"
    << "# echo4d cylindrical volume (see docs/formats.md): r fastest, then y, then phi;\n"
    << "# x = r cos(phi), y = y, z = r sin(phi) in mm\n"
    << "type: " << type << "\n"
    << "dimension: " << (lead ? 4 : 3) << "\n"
    << "sizes: " << (lead ? std::to_string(field_axis) + " " : "") << g.nr << " " << g.ny << " "
    << g.nphi << "\n"
    << "spacings: " << (lead ? "nan " : "") << number_text(g.dr) << " " << number_text(g.dy) << " "
    << number_text(dphi_deg) << "\n"
    << "axis mins: " << (lead ? "nan " : "") << "0 " << number_text(g.y0) << " "
    << number_text(phi0_deg) << "\n"
    << "kinds: " << (lead ? "vector " : "") << "domain domain domain\n"
    << "labels: " << (lead ? "\"" + fields + "\" " : "") << "\"r\" \"y\" \"phi\"\n"
    << "units: " << (lead ? "\"\" " : "") << "\"mm\" \"mm\" \"deg\"\n";
  if (type != "uchar") h << "endian: " << native_endian_name() << "\n";
  h << "encoding: " << (encoding == NrrdEncoding::gzip ? "gzip" : "raw") << "\n"
    << "echo4d_grid:=cylindrical\n"
    << "echo4d_dr_mm:=" << number_text(g.dr) << "\n"
    << "echo4d_y0_mm:=" << number_text(g.y0) << "\n"
    << "echo4d_dy_mm:=" << number_text(g.dy) << "\n"
    << "echo4d_phi0_deg:=" << number_text(phi0_deg) << "\n"
    << "echo4d_nphi:=" << g.nphi << "\n"
    << "echo4d_fields:=" << fields << "\n"
    << "echo4d_phase:=" << phase << "\n\n";
  return h.str();
}

// Streams bytes to a file, raw or through a gzip deflater, so large volumes are never held
// twice in memory.
class DataSink {
 public:
  DataSink(const fs::path& path, const fs::path& shown, NrrdEncoding encoding)
      : out_(path, std::ios::binary), shown_(shown), gzip_(encoding == NrrdEncoding::gzip) {
    if (!out_) throw InputError(shown_.string() + ": cannot open for writing");
    if (gzip_) {
      // windowBits 15 + 16: a gzip wrapper, which is what NRRD's "gzip" encoding means. Level 1:
      // volumes from 8-bit frames compress nearly as well at the fastest level.
      if (deflateInit2(&z_, 1, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK)
        throw InternalError("zlib deflateInit2 failed");
    }
  }
  ~DataSink() {
    if (gzip_) deflateEnd(&z_);
  }
  void text(const std::string& s) { out_.write(s.data(), static_cast<std::streamsize>(s.size())); }
  void data(const void* bytes, std::size_t n) {
    if (!gzip_) {
      out_.write(static_cast<const char*>(bytes), static_cast<std::streamsize>(n));
      return;
    }
    z_.next_in = static_cast<Bytef*>(const_cast<void*>(bytes));
    z_.avail_in = static_cast<uInt>(n);
    pump(Z_NO_FLUSH);
  }
  void finish() {
    if (gzip_) {
      z_.next_in = nullptr;
      z_.avail_in = 0;
      pump(Z_FINISH);
    }
    out_.close();
    if (!out_) throw InputError(shown_.string() + ": write failed (disk full?)");
  }

 private:
  void pump(int flush) {
    char buf[1 << 16];
    int rc = Z_OK;
    do {
      z_.next_out = reinterpret_cast<Bytef*>(buf);
      z_.avail_out = sizeof buf;
      rc = deflate(&z_, flush);
      if (rc == Z_STREAM_ERROR) throw InternalError("zlib deflate failed");
      out_.write(buf, static_cast<std::streamsize>(sizeof buf - z_.avail_out));
    } while (z_.avail_out == 0 || (flush == Z_FINISH && rc != Z_STREAM_END));
  }

  std::ofstream out_;
  fs::path shown_;
  bool gzip_;
  z_stream z_{};
};

void check_phase(int phase) {
  ECHO4D_CHECK_MSG(phase >= 0, "phase " << phase);
}

}  // namespace

NrrdEncoding parse_nrrd_encoding(const std::string& name) {
  if (name == "raw") return NrrdEncoding::raw;
  if (name == "gzip") return NrrdEncoding::gzip;
  throw InputError("NRRD encoding '" + name + "' is not one of raw|gzip");
}

void write_nrrd_fields(const fs::path& path, const CylindricalVolume& volume, int phase,
                       NrrdEncoding encoding) {
  check_phase(phase);
  const CylindricalGrid& g = volume.grid();
  std::string names;
  for (const auto& n : volume.field_names()) {
    ECHO4D_CHECK_MSG(n.find_first_of(",\"\n") == std::string::npos && n != kCoverageFieldName,
                     "field name '" << n << "'");
    names += (names.empty() ? "" : ",") + n;
  }
  const int nf = volume.field_count();
  write_file_atomically(path, [&](const fs::path& tmp) {
    DataSink sink(tmp, path, encoding);
    sink.text(header_text(g, "float", names, nf, phase, encoding));
    if (nf == 1) {
      const auto f = volume.field(0);
      sink.data(f.data(), f.size_bytes());
    } else {
      // Fields interleaved per sample (the leading NRRD axis), one φ plane at a time.
      const std::size_t plane = static_cast<std::size_t>(g.nr) * g.ny;
      std::vector<float> buf(plane * nf);
      for (int k = 0; k < g.nphi; ++k) {
        const std::size_t base = plane * k;
        for (int f = 0; f < nf; ++f) {
          const auto src = volume.field(f);
          for (std::size_t s = 0; s < plane; ++s) buf[s * nf + f] = src[base + s];
        }
        sink.data(buf.data(), buf.size() * sizeof(float));
      }
    }
    sink.finish();
  });
}

void write_nrrd_coverage(const fs::path& path, const CylindricalVolume& volume, int phase,
                         NrrdEncoding encoding) {
  check_phase(phase);
  write_file_atomically(path, [&](const fs::path& tmp) {
    DataSink sink(tmp, path, encoding);
    sink.text(header_text(volume.grid(), "uchar", kCoverageFieldName, 1, phase, encoding));
    sink.data(volume.coverage().data(), volume.coverage().size());
    sink.finish();
  });
}

// ---------------------------------------------------------------------------------------------
// Reading

namespace {

std::string trim(std::string s) {
  const auto b = s.find_first_not_of(" \t\r");
  const auto e = s.find_last_not_of(" \t\r");
  return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}

[[noreturn]] void fail(const fs::path& path, const std::string& problem) {
  throw InputError(path.string() + ": " + problem);
}

std::vector<std::string> words(const std::string& s) {
  std::istringstream is(s);
  std::vector<std::string> out;
  for (std::string w; is >> w;) out.push_back(w);
  return out;
}

long integer_of(const fs::path& path, const std::string& what, const std::string& text) {
  long v = 0;
  auto [p, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || p != text.data() + text.size())
    fail(path, what + " '" + text + "' is not an integer");
  return v;
}

double number_of(const fs::path& path, const std::string& what, const std::string& text) {
  double v = 0;
  auto [p, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || p != text.data() + text.size() || !std::isfinite(v))
    fail(path, what + " '" + text + "' is not a finite number");
  return v;
}

const std::string& required_key(const NrrdHeader& h, const fs::path& path, const std::string& key) {
  auto it = h.keys.find(key);
  if (it == h.keys.end())
    fail(path, "missing key '" + key + ":=' (not an echo4d cylindrical NRRD?)");
  return it->second;
}

const std::string& required_field(const NrrdHeader& h, const fs::path& path,
                                  const std::string& field) {
  auto it = h.fields.find(field);
  if (it == h.fields.end()) fail(path, "missing NRRD field '" + field + ":'");
  return it->second;
}

// The NRRD sample types echo4d converts to its float fields, with every name the NRRD format
// (teem) gives each: volumes come from any tool, and a uchar or short volume is as legitimate
// as a float one.
enum class SampleKind { signed_integer, unsigned_integer, floating };
struct SampleType {
  const char* name;  // as messages print it
  std::size_t bytes;
  SampleKind kind;
  std::vector<std::string> aliases;
};

const std::vector<SampleType>& sample_types() {
  using K = SampleKind;
  static const std::vector<SampleType> types = {
      {"int8", 1, K::signed_integer, {"char", "signed char", "int8", "int8_t"}},
      {"uint8", 1, K::unsigned_integer, {"uchar", "unsigned char", "uint8", "uint8_t"}},
      {"int16",
       2,
       K::signed_integer,
       {"short", "short int", "signed short", "signed short int", "int16", "int16_t"}},
      {"uint16",
       2,
       K::unsigned_integer,
       {"ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"}},
      {"int32", 4, K::signed_integer, {"int", "signed int", "int32", "int32_t"}},
      {"uint32", 4, K::unsigned_integer, {"uint", "unsigned int", "uint32", "uint32_t"}},
      {"int64",
       8,
       K::signed_integer,
       {"longlong", "long long", "long long int", "signed long long", "signed long long int",
        "int64", "int64_t"}},
      {"uint64",
       8,
       K::unsigned_integer,
       {"ulonglong", "unsigned long long", "unsigned long long int", "uint64", "uint64_t"}},
      {"float", 4, K::floating, {"float"}},
      {"double", 8, K::floating, {"double"}},
  };
  return types;
}

const SampleType& sample_type_of(const fs::path& path, const std::string& type) {
  for (const SampleType& t : sample_types())
    if (std::find(t.aliases.begin(), t.aliases.end(), type) != t.aliases.end()) return t;
  fail(path, "NRRD type '" + type +
                 "' is not supported (echo4d reads signed and unsigned 8-, 16-, 32- and 64-bit "
                 "integers, float and double; 'block' has no numeric meaning)");
}

// A grid spacing key, refused with its own name when zero, negative or below the smallest
// spacing (recon/grid/limits.h): the grid's own check would not say which key of the file it was.
double spacing_of(const NrrdHeader& h, const fs::path& path, const std::string& key) {
  const std::string& text = required_key(h, path, key);
  const double v = number_of(path, key, text);
  if (!(v >= kMinSpacing))
    fail(path, key + " '" + text + "' is not a spacing echo4d accepts (at least " +
                   kMinSpacingText + " mm)");
  return v;
}

struct Layout {
  CylindricalGrid grid;
  std::vector<std::string> fields;
  int phase = 0;
  bool gzip = false;
  bool swap = false;
  const SampleType* type = nullptr;
};

// A volume file takes any numeric type (`coverage` false); a coverage mask is uchar.
Layout layout_of(const NrrdHeader& h, const fs::path& path, bool coverage) {
  Layout L;
  const std::string type = required_field(h, path, "type");
  L.type = &sample_type_of(path, type);
  if (coverage && std::string(L.type->name) != "uint8")
    fail(path, "NRRD type is '" + type + "', expected 'uchar' for a coverage mask");
  if (required_key(h, path, "echo4d_grid") != "cylindrical")
    fail(path, "echo4d_grid is '" + h.keys.at("echo4d_grid") + "', expected 'cylindrical'");
  std::string list = required_key(h, path, "echo4d_fields");
  for (std::size_t start = 0;;) {
    const auto comma = list.find(',', start);
    L.fields.push_back(trim(list.substr(start, comma - start)));
    if (L.fields.back().empty()) fail(path, "echo4d_fields '" + list + "' has an empty name");
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  CylindricalGrid& g = L.grid;
  g.dr = spacing_of(h, path, "echo4d_dr_mm");
  g.y0 = number_of(path, "echo4d_y0_mm", required_key(h, path, "echo4d_y0_mm"));
  g.dy = spacing_of(h, path, "echo4d_dy_mm");
  g.phi0 =
      number_of(path, "echo4d_phi0_deg", required_key(h, path, "echo4d_phi0_deg")) / kDegPerRad;
  const long nphi = integer_of(path, "echo4d_nphi", required_key(h, path, "echo4d_nphi"));
  const long phase = integer_of(path, "echo4d_phase", required_key(h, path, "echo4d_phase"));
  if (phase < 0) fail(path, "echo4d_phase " + std::to_string(phase) + " is negative");
  L.phase = static_cast<int>(phase);

  const int nf = static_cast<int>(L.fields.size());
  const long dim = integer_of(path, "dimension", required_field(h, path, "dimension"));
  const long want_dim = nf > 1 ? 4 : 3;
  if (dim != want_dim)
    fail(path, "dimension is " + std::to_string(dim) + ", expected " + std::to_string(want_dim) +
                   " for " + std::to_string(nf) + " field(s)");
  const auto sizes = words(required_field(h, path, "sizes"));
  if (static_cast<long>(sizes.size()) != dim)
    fail(path, "'sizes' lists " + std::to_string(sizes.size()) + " axes, dimension is " +
                   std::to_string(dim));
  std::vector<long> n;
  for (const auto& s : sizes) {
    n.push_back(integer_of(path, "size", s));
    if (n.back() < 1 || n.back() > (1L << 24)) fail(path, "axis size " + s + " is out of range");
  }
  if (nf > 1 && n[0] != nf)
    fail(path, "leading axis has size " + std::to_string(n[0]) + " but echo4d_fields names " +
                   std::to_string(nf) + " fields");
  const std::size_t o = nf > 1 ? 1 : 0;
  g.nr = static_cast<int>(n[o]);
  g.ny = static_cast<int>(n[o + 1]);
  g.nphi = static_cast<int>(n[o + 2]);
  if (g.nphi != nphi)
    fail(path, "the phi axis has " + std::to_string(g.nphi) + " samples but echo4d_nphi is " +
                   std::to_string(nphi));
  g.validate(path.string());

  const std::string enc = required_field(h, path, "encoding");
  if (enc == "gzip" || enc == "gz") {
    L.gzip = true;
  } else if (enc != "raw") {
    fail(path, "encoding '" + enc + "' is not supported (echo4d reads raw and gzip)");
  }
  if (L.type->bytes > 1) {
    const std::string endian = required_field(h, path, "endian");
    if (endian != "little" && endian != "big") fail(path, "endian '" + endian + "' is unknown");
    L.swap = endian != native_endian_name();
  }
  return L;
}

// Raw data: the bytes after the header must be exactly the `n` the header implies. Checked before
// anything is allocated, so a small file cannot claim a large volume (gzip data is bounded by
// the volume budget instead, and its stream checked while it is read).
void check_raw_length(const fs::path& path, const NrrdHeader& h, std::size_t n) {
  std::error_code ec;
  const std::uintmax_t file_size = fs::file_size(path, ec);
  if (ec) fail(path, "cannot read its size (" + ec.message() + ")");
  const std::uintmax_t stored = file_size > h.data_offset ? file_size - h.data_offset : 0;
  if (stored < n)
    fail(path, "data is truncated: expected " + std::to_string(n) + " bytes, found " +
                   std::to_string(stored));
  if (stored > n)
    fail(path, "data is " + std::to_string(stored - n) + " bytes longer than the header's " +
                   std::to_string(n));
}

// Reads exactly `n` bytes of data after the header into `out`, raw or gunzipped.
void read_data(const fs::path& path, const NrrdHeader& h, bool gzip, char* out, std::size_t n) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open");
  in.seekg(static_cast<std::streamoff>(h.data_offset));
  if (!gzip) {
    check_raw_length(path, h, n);  // again: the file may have changed since
    in.read(out, static_cast<std::streamsize>(n));
    if (!in) fail(path, "read failed");
    return;
  }
  // A gzip file may hold several members one after another (gzip's own concatenation, pigz,
  // bgzip): each is inflated in turn. Bytes after the last member that do not start another one
  // are refused, not ignored: they mean a damaged or mis-assembled file.
  z_stream z{};
  if (inflateInit2(&z, 15 + 32) != Z_OK) throw InternalError("zlib inflateInit2 failed");
  std::vector<char> in_buf(1 << 16), out_buf(1 << 16);
  std::size_t produced = 0;
  std::uintmax_t member_start = 0;  // offset of the current member in the data
  bool member_ended = false;        // the last member ended and nothing has followed yet
  int rc = Z_OK;
  std::string problem;
  while (problem.empty()) {
    if (z.avail_in == 0) {
      in.read(in_buf.data(), static_cast<std::streamsize>(in_buf.size()));
      z.avail_in = static_cast<uInt>(in.gcount());
      z.next_in = reinterpret_cast<Bytef*>(in_buf.data());
      if (z.avail_in == 0) break;  // the file ended
    }
    if (member_ended) {  // more bytes after a member: another member, or garbage
      member_start += z.total_in;
      if (inflateReset(&z) != Z_OK) throw InternalError("zlib inflateReset failed");
      member_ended = false;
    }
    z.next_out = reinterpret_cast<Bytef*>(out_buf.data());
    z.avail_out = static_cast<uInt>(out_buf.size());
    rc = inflate(&z, Z_NO_FLUSH);
    if (rc != Z_OK && rc != Z_STREAM_END && rc != Z_BUF_ERROR) {
      if (member_start > 0 && z.total_in <= 2 && z.total_out == 0) {
        std::error_code ec;
        const std::uintmax_t size = fs::file_size(path, ec);
        const std::uintmax_t after = size - h.data_offset - member_start;
        problem = "gzip data is followed by " + std::to_string(after) +
                  " bytes that are not gzip data (trailing garbage)";
      } else {
        problem = "gzip data is corrupt (" + std::string(z.msg ? z.msg : "zlib error") + ")";
      }
      break;
    }
    const std::size_t got = out_buf.size() - z.avail_out;
    if (produced + got > n) {
      problem = "gzip data holds more than the header's " + std::to_string(n) + " bytes";
      break;
    }
    std::memcpy(out + produced, out_buf.data(), got);
    produced += got;
    if (rc == Z_STREAM_END) member_ended = true;
  }
  inflateEnd(&z);
  if (!problem.empty()) fail(path, problem);
  if (produced != n || !member_ended)
    fail(path, "gzip data is truncated: expected " + std::to_string(n) + " bytes, got " +
                   std::to_string(produced));
}

// Value `index` of the stored data, as a T, its bytes reversed if the file's order is not ours.
template <typename T>
T stored_value(const char* data, std::size_t index, bool swap) {
  unsigned char b[sizeof(T)];
  std::memcpy(b, data + index * sizeof(T), sizeof(T));
  if (swap) std::reverse(b, b + sizeof(T));
  T value;
  std::memcpy(&value, b, sizeof(T));
  return value;
}

template <typename T>
void convert_as(const fs::path& path, bool swap, const char* data,
                const std::vector<std::span<float>>& fields) {
  const std::size_t nf = fields.size(), count = fields.front().size();
  for (std::size_t s = 0; s < count; ++s)
    for (std::size_t f = 0; f < nf; ++f) {
      const T value = stored_value<T>(data, s * nf + f, swap);
      if constexpr (std::is_same_v<T, double>) {
        // A finite double beyond float's range would become an infinite sample unnoticed.
        if (std::isfinite(value) && std::fabs(value) > std::numeric_limits<float>::max())
          fail(path, "value " + number_text(value) + " at sample " + std::to_string(s) +
                         " does not fit the float echo4d renders in");
      }
      fields[f][s] = static_cast<float>(value);
    }
}

// The stored samples (interleaved per sample when there are several fields) converted to the
// float fields echo4d renders: integers exactly up to 2^24, doubles rounded to nearest.
void convert_samples(const fs::path& path, const SampleType& type, bool swap, const char* data,
                     const std::vector<std::span<float>>& fields) {
  const bool is_signed = type.kind == SampleKind::signed_integer;
  if (type.kind == SampleKind::floating)
    return type.bytes == 4 ? convert_as<float>(path, swap, data, fields)
                           : convert_as<double>(path, swap, data, fields);
  switch (type.bytes) {
    case 1:
      return is_signed ? convert_as<std::int8_t>(path, swap, data, fields)
                       : convert_as<std::uint8_t>(path, swap, data, fields);
    case 2:
      return is_signed ? convert_as<std::int16_t>(path, swap, data, fields)
                       : convert_as<std::uint16_t>(path, swap, data, fields);
    case 4:
      return is_signed ? convert_as<std::int32_t>(path, swap, data, fields)
                       : convert_as<std::uint32_t>(path, swap, data, fields);
    default:
      return is_signed ? convert_as<std::int64_t>(path, swap, data, fields)
                       : convert_as<std::uint64_t>(path, swap, data, fields);
  }
}

}  // namespace

NrrdHeader read_nrrd_header(const fs::path& path) {
  require_regular_file(path, "the NRRD file");
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open for reading");
  NrrdHeader h;
  std::string line;
  if (!std::getline(in, line)) fail(path, "empty file");
  // Counted as read, '\r' included: a CRLF header's data starts after the last "\r\n".
  std::size_t consumed = line.size() + 1;
  line = trim(line);
  if (line.size() != 8 || line.rfind("NRRD000", 0) != 0 || line[7] < '1' || line[7] > '5')
    fail(path, "not a NRRD file (first line is not NRRD0001..NRRD0005)");
  h.magic = line;
  for (int number = 2;; ++number) {
    if (!std::getline(in, line)) fail(path, "header has no blank line before the data");
    consumed += line.size() + 1;
    if (consumed > kMaxHeaderBytes) fail(path, "header is longer than 64 KiB (not a NRRD header?)");
    const std::string t = trim(line);
    if (t.empty()) break;
    if (t[0] == '#') continue;
    const auto kv = t.find(":=");
    const auto colon = t.find(": ");
    if (kv != std::string::npos && (colon == std::string::npos || kv < colon)) {
      h.keys[t.substr(0, kv)] = t.substr(kv + 2);
    } else if (colon != std::string::npos) {
      h.fields[t.substr(0, colon)] = trim(t.substr(colon + 2));
    } else {
      fail(path, "header line " + std::to_string(number) + " '" + t +
                     "' is neither 'field: value' nor 'key:=value'");
    }
  }
  h.data_offset = consumed;
  if (h.fields.count("data file") || h.fields.count("datafile"))
    fail(path, "detached data ('data file:') is not supported: echo4d volumes have attached data");
  for (const char* skip : {"line skip", "lineskip", "byte skip", "byteskip"})
    if (h.fields.count(skip) && h.fields.at(skip) != "0")
      fail(path, std::string("'") + skip + "' " + h.fields.at(skip) +
                     " is not supported (echo4d reads attached data starting right after the "
                     "header's blank line)");
  return h;
}

CylindricalNrrd read_cylindrical_nrrd(const fs::path& fields_path, const fs::path& coverage_path) {
  const NrrdHeader fh = read_nrrd_header(fields_path);
  const NrrdHeader ch = read_nrrd_header(coverage_path);
  const Layout fl = layout_of(fh, fields_path, false);
  const Layout cl = layout_of(ch, coverage_path, true);
  if (cl.fields != std::vector<std::string>{kCoverageFieldName})
    fail(coverage_path, "echo4d_fields is not 'coverage' (is this the volume file?)");
  for (const auto& name : fl.fields)
    if (name == kCoverageFieldName)
      fail(fields_path, "echo4d_fields is 'coverage': this is a coverage mask, not a volume");
  if (!(fl.grid == cl.grid))
    fail(coverage_path, "grid " + cl.grid.to_string() + " differs from the volume's " +
                            fl.grid.to_string() + " in " + fields_path.string());
  if (fl.phase != cl.phase)
    fail(coverage_path, "echo4d_phase " + std::to_string(cl.phase) + " differs from the volume's " +
                            std::to_string(fl.phase));

  // Before any allocation: the size against the budget (as a product that cannot overflow),
  // then raw data's length against the header. Native single-field float data is read straight
  // into the field; anything else (another type, another byte order, interleaved fields) is
  // read whole, then converted, so its bytes count against the budget too.
  const CylindricalGrid& g = fl.grid;
  const std::size_t nf = fl.fields.size(), bytes_each = fl.type->bytes;
  const bool direct =
      nf == 1 && fl.type->kind == SampleKind::floating && bytes_each == 4 && !fl.swap;
  check_volume_size(fields_path.string(), static_cast<std::size_t>(g.nr),
                    static_cast<std::size_t>(g.ny), static_cast<std::size_t>(g.nphi),
                    nf * sizeof(float) + 1 + (direct ? 0 : nf * bytes_each), 1);
  if (!fl.gzip) check_raw_length(fields_path, fh, g.sample_count() * nf * bytes_each);
  if (!cl.gzip) check_raw_length(coverage_path, ch, g.sample_count());
  CylindricalNrrd result{CylindricalVolume(fl.grid, fl.fields), fl.phase};
  CylindricalVolume& v = result.volume;
  v.set_source(fields_path.string());  // later errors about its fields name the file
  const std::size_t count = fl.grid.sample_count();
  if (direct) {
    auto f = v.field(0);
    read_data(fields_path, fh, fl.gzip, reinterpret_cast<char*>(f.data()), f.size_bytes());
  } else {
    std::vector<char> stored(count * nf * bytes_each);
    read_data(fields_path, fh, fl.gzip, stored.data(), stored.size());
    std::vector<std::span<float>> fields;
    for (std::size_t f = 0; f < nf; ++f) fields.push_back(v.field(static_cast<int>(f)));
    convert_samples(fields_path, *fl.type, fl.swap, stored.data(), fields);
  }
  read_data(coverage_path, ch, cl.gzip, reinterpret_cast<char*>(v.coverage().data()),
            v.coverage().size());
  for (std::size_t s = 0; s < count; ++s)
    if (v.coverage()[s] > kGapFilled)
      fail(coverage_path, "coverage value " + std::to_string(v.coverage()[s]) + " at sample " +
                              std::to_string(s) + " is not 0, 1 or 2");
  return result;
}

}  // namespace echo4d::grid
