// The echo4d NRRD dialect: exact round trips (raw, gzip; one and two fields), an independent
// reader (VTK's vtkNrrdReader) seeing the same arrays and spacings, and clear errors for every
// kind of damaged or mismatched file.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <vtkDataArray.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkNrrdReader.h>
#include <vtkPointData.h>
#include <zlib.h>

#include <bit>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <sstream>

#include "recon/cylindrical/cyl_field.h"
#include "recon/grid/nrrd_io.h"
#include "recon/grid/rect_volume.h"
#include "render/util/error.h"

namespace echo4d::grid {
namespace {
namespace fs = std::filesystem;

class NrrdTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("echo4d_nrrd_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // nr > 9 on purpose: vtkNrrdReader takes a fastest axis of at most 9 samples for vector
  // components (its documented guess), which is not what an r axis is.
  static CylindricalVolume volume(std::vector<std::string> fields, unsigned seed) {
    CylindricalGrid g;
    g.nr = 13;
    g.ny = 6;
    g.nphi = 8;
    g.dr = 0.45;
    g.y0 = 1.8;
    g.dy = 0.9;
    g.phi0 = 7.5 * std::numbers::pi / 180.0;
    CylindricalVolume v(g, std::move(fields));
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-2.0f, 5.0f);
    for (int f = 0; f < v.field_count(); ++f)
      for (float& x : v.field(f)) x = u(rng);
    for (std::size_t s = 0; s < v.coverage().size(); ++s)
      v.coverage()[s] = static_cast<std::uint8_t>(s % 3);
    return v;
  }

  static void expect_equal(const CylindricalVolume& a, const CylindricalVolume& b) {
    ASSERT_EQ(a.grid(), b.grid()) << a.grid().to_string() << " vs " << b.grid().to_string();
    ASSERT_EQ(a.field_names(), b.field_names());
    for (int f = 0; f < a.field_count(); ++f)
      for (std::size_t s = 0; s < a.grid().sample_count(); ++s)
        ASSERT_EQ(a.field(f)[s], b.field(f)[s]) << "field " << f << " sample " << s;
    for (std::size_t s = 0; s < a.grid().sample_count(); ++s)
      ASSERT_EQ(a.coverage()[s], b.coverage()[s]) << "coverage sample " << s;
  }

  std::string expect_read_error(const fs::path& fields, const fs::path& coverage) {
    try {
      read_cylindrical_nrrd(fields, coverage);
    } catch (const InputError& e) {
      return e.what();
    }
    ADD_FAILURE() << "no InputError for " << fields << ", " << coverage;
    return "";
  }

  static std::string slurp(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }
  static void spit(const fs::path& p, const std::string& s) {
    std::ofstream(p, std::ios::binary) << s;
  }

  fs::path dir_;
};

TEST_F(NrrdTest, RoundTripIsExactForEveryEncodingAndFieldCount) {
  for (const auto encoding : {NrrdEncoding::raw, NrrdEncoding::gzip}) {
    for (const auto& fields : {std::vector<std::string>{"intensity"},
                               std::vector<std::string>{"absorption", "emission"}}) {
      const CylindricalVolume v = volume(fields, 42);
      const fs::path vf = dir_ / "v.nrrd", cf = dir_ / "c.nrrd";
      write_nrrd_fields(vf, v, 3, encoding);
      write_nrrd_coverage(cf, v, 3, encoding);
      const CylindricalNrrd back = read_cylindrical_nrrd(vf, cf);
      EXPECT_EQ(back.phase, 3);
      expect_equal(v, back.volume);
    }
  }
  // Nothing but the two outputs is left in the folder (the temporaries were renamed).
  int files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir_)) ++files;
  EXPECT_EQ(files, 2);
}

TEST_F(NrrdTest, HeaderCarriesTheCylindricalGeometry) {
  const CylindricalVolume v = volume({"intensity"}, 1);
  write_nrrd_fields(dir_ / "v.nrrd", v, 4, NrrdEncoding::raw);
  const NrrdHeader h = read_nrrd_header(dir_ / "v.nrrd");
  EXPECT_EQ(h.magic, "NRRD0004");
  EXPECT_EQ(h.keys.at("echo4d_grid"), "cylindrical");
  EXPECT_EQ(std::stod(h.keys.at("echo4d_dr_mm")), 0.45);
  EXPECT_EQ(std::stod(h.keys.at("echo4d_y0_mm")), 1.8);
  EXPECT_EQ(std::stod(h.keys.at("echo4d_dy_mm")), 0.9);
  EXPECT_NEAR(std::stod(h.keys.at("echo4d_phi0_deg")), 7.5, 1e-12);
  EXPECT_EQ(h.keys.at("echo4d_nphi"), "8");
  EXPECT_EQ(h.keys.at("echo4d_fields"), "intensity");
  EXPECT_EQ(h.keys.at("echo4d_phase"), "4");
  EXPECT_EQ(h.fields.at("sizes"), "13 6 8");
  EXPECT_EQ(h.fields.at("type"), "float");
  EXPECT_EQ(h.fields.at("encoding"), "raw");
  // Raw data starts right after the header: the file is exactly header + 4 bytes per sample.
  EXPECT_EQ(fs::file_size(dir_ / "v.nrrd"), h.data_offset + 13 * 6 * 8 * sizeof(float));
}

// vtkNrrdReader is an independent NRRD implementation: it must see our dimensions, spacings and
// every value, in r-fastest order, for both encodings and for the uchar coverage file.
TEST_F(NrrdTest, VtkNrrdReaderReadsTheArrays) {
  for (const auto encoding : {NrrdEncoding::raw, NrrdEncoding::gzip}) {
    const CylindricalVolume v = volume({"intensity"}, 7);
    const CylindricalGrid& g = v.grid();
    write_nrrd_fields(dir_ / "v.nrrd", v, 0, encoding);
    write_nrrd_coverage(dir_ / "c.nrrd", v, 0, encoding);

    vtkNew<vtkNrrdReader> reader;
    ASSERT_EQ(reader->CanReadFile((dir_ / "v.nrrd").c_str()), 2);
    reader->SetFileName((dir_ / "v.nrrd").c_str());
    reader->Update();
    vtkImageData* image = reader->GetOutput();
    int dims[3];
    image->GetDimensions(dims);
    ASSERT_EQ(dims[0], g.nr);
    ASSERT_EQ(dims[1], g.ny);
    ASSERT_EQ(dims[2], g.nphi);
    double spacing[3];
    image->GetSpacing(spacing);
    EXPECT_DOUBLE_EQ(spacing[0], g.dr);
    EXPECT_DOUBLE_EQ(spacing[1], g.dy);
    EXPECT_NEAR(spacing[2], 360.0 / g.nphi, 1e-12);
    vtkDataArray* values = image->GetPointData()->GetScalars();
    ASSERT_NE(values, nullptr);
    ASSERT_EQ(values->GetNumberOfComponents(), 1);
    for (int k = 0; k < g.nphi; ++k)
      for (int j = 0; j < g.ny; ++j)
        for (int i = 0; i < g.nr; ++i) {
          const int ijk[3] = {i, j, k};
          ASSERT_EQ(values->GetTuple1(image->ComputePointId(const_cast<int*>(ijk))),
                    v.at(0, i, j, k))
              << "sample (" << i << ", " << j << ", " << k << ")";
        }

    vtkNew<vtkNrrdReader> cov_reader;
    cov_reader->SetFileName((dir_ / "c.nrrd").c_str());
    cov_reader->Update();
    vtkDataArray* cov = cov_reader->GetOutput()->GetPointData()->GetScalars();
    ASSERT_NE(cov, nullptr);
    ASSERT_EQ(cov->GetNumberOfTuples(), static_cast<vtkIdType>(g.sample_count()));
    for (std::size_t s = 0; s < g.sample_count(); ++s)
      ASSERT_EQ(cov->GetTuple1(static_cast<vtkIdType>(s)), v.coverage()[s]) << "sample " << s;
  }
}

// Raw only: VTK 9.1's vtkNrrdReader misreads gzip data when a leading field axis is present
// (our own reader round-trips those files exactly, see above; docs/formats.md).
TEST_F(NrrdTest, VtkNrrdReaderSeesTwoFieldsAsComponents) {
  const CylindricalVolume v = volume({"absorption", "emission"}, 9);
  write_nrrd_fields(dir_ / "v.nrrd", v, 0, NrrdEncoding::raw);
  vtkNew<vtkNrrdReader> reader;
  reader->SetFileName((dir_ / "v.nrrd").c_str());
  reader->Update();
  vtkDataArray* values = reader->GetOutput()->GetPointData()->GetScalars();
  ASSERT_NE(values, nullptr);
  ASSERT_EQ(values->GetNumberOfComponents(), 2);
  ASSERT_EQ(values->GetNumberOfTuples(), static_cast<vtkIdType>(v.grid().sample_count()));
  for (std::size_t s = 0; s < v.grid().sample_count(); ++s) {
    ASSERT_EQ(values->GetComponent(static_cast<vtkIdType>(s), 0), v.field(0)[s]);
    ASSERT_EQ(values->GetComponent(static_cast<vtkIdType>(s), 1), v.field(1)[s]);
  }
}

// A NRRD may hold σ and ε directly: a NaN or negative sample is refused when a renderer builds
// its field, naming the file it came from and the sample.
TEST_F(NrrdTest, ABadFieldSampleIsRefusedNamingTheFile) {
  CylindricalVolume v = volume({"absorption", "emission"}, 11);
  for (int f = 0; f < 2; ++f)
    for (float& x : v.field(f)) x = std::fabs(x);
  v.field(1)[13 * 2 + 4] = -0.5f;  // i = 4, j = 2, k = 0
  const fs::path vf = dir_ / "bad.nrrd", cf = dir_ / "bad_coverage.nrrd";
  write_nrrd_fields(vf, v, 0, NrrdEncoding::raw);
  write_nrrd_coverage(cf, v, 0, NrrdEncoding::raw);
  const CylindricalNrrd read = read_cylindrical_nrrd(vf, cf);
  try {
    recon::CylField field(read.volume);
    ADD_FAILURE() << "a negative emission sample was accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(
        std::string(e.what()).rfind(vf.string() + ": field 'emission' sample (i=4, j=2, k=0)", 0),
        0u)
        << e.what();
  }
}

TEST_F(NrrdTest, DamagedAndMismatchedFilesGiveClearErrors) {
  const CylindricalVolume v = volume({"intensity"}, 3);
  const fs::path vf = dir_ / "v.nrrd", cf = dir_ / "c.nrrd", bad = dir_ / "bad.nrrd";
  write_nrrd_fields(vf, v, 2, NrrdEncoding::raw);
  write_nrrd_coverage(cf, v, 2, NrrdEncoding::raw);
  const std::string good = slurp(vf);
  auto expect_message = [&](const std::string& content, const std::string& needle) {
    spit(bad, content);
    const std::string msg = expect_read_error(bad, cf);
    EXPECT_NE(msg.find(bad.string()), std::string::npos) << msg;
    EXPECT_NE(msg.find(needle), std::string::npos) << "wanted '" << needle << "' in: " << msg;
  };
  expect_message(good.substr(0, good.size() - 10), "truncated");
  expect_message(good + "xx", "longer");
  expect_message("P6\n1 1\n255\n", "not a NRRD file");
  std::string s = good;
  s.replace(s.find("echo4d_nphi:=8"), 14, "echo4d_nphi:=9");
  expect_message(s, "echo4d_nphi is 9");
  s = good;
  s.replace(s.find("echo4d_grid:=cylindrical"), 24, "echo4d_grud:=cylindrical");
  expect_message(s, "missing key 'echo4d_grid:='");
  s = good;
  s.replace(s.find("type: float"), 11, "type: block");
  expect_message(s, "NRRD type 'block' is not supported");
  s = good;
  s.replace(s.find("encoding: raw"), 13, "byte skip: 4\nencoding: raw");
  expect_message(s, "'byte skip' 4 is not supported (echo4d reads attached data starting right");
  s = good;  // a legal type whose data the file does not hold (2 bytes a sample, 4 stored)
  s.replace(s.find("type: float"), 11, "type: short");
  expect_message(s, "longer than the header's");
  s = good;
  s.replace(s.find("encoding: raw"), 13, "encoding: hex");
  expect_message(s, "encoding 'hex'");
  s = good;
  s.replace(s.find("encoding: raw"), 13, "data file: x.raw");
  expect_message(s, "detached data");
  s = good;
  s.replace(s.find("echo4d_dr_mm:=0.45"), 18, "echo4d_dr_mm:=abc");
  expect_message(s, "echo4d_dr_mm 'abc' is not a finite number");

  // A corrupt gzip stream.
  write_nrrd_fields(dir_ / "g.nrrd", v, 2, NrrdEncoding::gzip);
  std::string gz = slurp(dir_ / "g.nrrd");
  const std::size_t data = read_nrrd_header(dir_ / "g.nrrd").data_offset;
  for (std::size_t i = data + 20; i < gz.size() - 8; i += 7)
    gz[i] = static_cast<char>(gz[i] ^ 0x5a);
  expect_message(gz, "gzip data");
  expect_message(slurp(dir_ / "g.nrrd").substr(0, data + 30), "gzip data is truncated");

  // The two files swapped, and a coverage file of another phase or grid.
  EXPECT_NE(expect_read_error(cf, vf).find("expected 'uchar' for a coverage mask"),
            std::string::npos);
  write_nrrd_coverage(dir_ / "c5.nrrd", v, 5, NrrdEncoding::raw);
  EXPECT_NE(expect_read_error(vf, dir_ / "c5.nrrd").find("echo4d_phase 5 differs"),
            std::string::npos);
  CylindricalGrid other = v.grid();
  other.dy = 1.0;
  write_nrrd_coverage(dir_ / "cg.nrrd", CylindricalVolume(other, {"intensity"}), 2,
                      NrrdEncoding::raw);
  EXPECT_NE(expect_read_error(vf, dir_ / "cg.nrrd").find("differs from the volume's"),
            std::string::npos);
  EXPECT_NE(expect_read_error(dir_ / "absent.nrrd", cf).find("cannot open"), std::string::npos);
}

// `bytes` compressed as one gzip member (what NRRD's gzip encoding holds, as gzip(1) writes it).
std::string gzip_member(const std::string& bytes) {
  z_stream z{};
  EXPECT_EQ(deflateInit2(&z, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY), Z_OK);
  std::string out(deflateBound(&z, static_cast<uLong>(bytes.size())) + 64, '\0');
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(bytes.data()));
  z.avail_in = static_cast<uInt>(bytes.size());
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&z, Z_FINISH), Z_STREAM_END);
  out.resize(z.total_out);
  deflateEnd(&z);
  return out;
}

// `value` stored as T in the given byte order.
template <typename T>
std::string stored(double value, bool big_endian) {
  const T v = static_cast<T>(value);
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big_endian != (std::endian::native == std::endian::big)) std::reverse(b, b + sizeof(T));
  return std::string(b, sizeof(T));
}

// Splits a file written by write_nrrd_fields into its header (blank line included) and data.
std::pair<std::string, std::string> header_and_data(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  const std::string all(std::istreambuf_iterator<char>(in), {});
  const std::size_t offset = read_nrrd_header(p).data_offset;
  return {all.substr(0, offset), all.substr(offset)};
}

// What other tools write: every numeric NRRD type under each of its spec names, in either byte
// order, raw or gzip, one field or two, reads back as the same values as the float file holding
// them (integers small enough to be exact in every type; negative ones for signed types).
TEST_F(NrrdTest, EveryNumericTypeReadsBackAsTheFloatFileDoes) {
  struct Type {
    std::vector<std::string> names;
    bool is_signed;
    std::string (*store)(double, bool);
  };
  const std::vector<Type> types = {
      {{"uchar", "unsigned char", "uint8", "uint8_t"}, false, stored<std::uint8_t>},
      {{"char", "signed char", "int8", "int8_t"}, true, stored<std::int8_t>},
      {{"ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"},
       false,
       stored<std::uint16_t>},
      {{"short", "short int", "signed short", "signed short int", "int16", "int16_t"},
       true,
       stored<std::int16_t>},
      {{"uint", "unsigned int", "uint32", "uint32_t"}, false, stored<std::uint32_t>},
      {{"int", "signed int", "int32", "int32_t"}, true, stored<std::int32_t>},
      {{"longlong", "int64"}, true, stored<std::int64_t>},
      {{"ulonglong", "uint64_t"}, false, stored<std::uint64_t>},
      {{"double"}, true, stored<double>},
      {{"float"}, true, stored<float>},
  };
  for (const auto& fields : {std::vector<std::string>{"intensity"},
                             std::vector<std::string>{"absorption", "emission"}}) {
    for (const Type& type : types) {
      CylindricalVolume v = volume(fields, 5);
      for (int f = 0; f < v.field_count(); ++f)
        for (std::size_t s = 0; s < v.grid().sample_count(); ++s)
          v.field(f)[s] = static_cast<float>((s * 7 + static_cast<std::size_t>(f) * 3) % 101) -
                          (type.is_signed ? 50.0f : 0.0f);
      const fs::path ff = dir_ / "float.nrrd", cf = dir_ / "c.nrrd", tf = dir_ / "typed.nrrd";
      write_nrrd_fields(ff, v, 1, NrrdEncoding::raw);
      write_nrrd_coverage(cf, v, 1, NrrdEncoding::raw);
      const CylindricalNrrd reference = read_cylindrical_nrrd(ff, cf);
      const std::string header = header_and_data(ff).first;
      for (const std::string& name : type.names)
        for (const bool big : {false, true})
          for (const auto encoding : {NrrdEncoding::raw, NrrdEncoding::gzip}) {
            std::string data;
            for (std::size_t s = 0; s < v.grid().sample_count(); ++s)
              for (int f = 0; f < v.field_count(); ++f) data += type.store(v.field(f)[s], big);
            std::string h = header;
            h.replace(h.find("type: float"), 11, "type: " + name);
            h.replace(h.find(std::string("endian: ") +
                             (std::endian::native == std::endian::big ? "big" : "little")),
                      std::endian::native == std::endian::big ? 11 : 14,
                      big ? "endian: big" : "endian: little");
            if (encoding == NrrdEncoding::gzip) {
              h.replace(h.find("encoding: raw"), 13, "encoding: gzip");
              data = gzip_member(data);
            }
            spit(tf, h + data);
            SCOPED_TRACE("type '" + name + "', " + (big ? "big" : "little") + " endian, " +
                         (encoding == NrrdEncoding::gzip ? "gzip" : "raw") + ", " +
                         std::to_string(fields.size()) + " field(s)");
            const CylindricalNrrd back = read_cylindrical_nrrd(tf, cf);
            expect_equal(reference.volume, back.volume);
          }
    }
  }
}

// Values a float cannot hold are refused, not turned into infinities; an unknown type says what
// is read.
TEST_F(NrrdTest, DoublesBeyondFloatAndUnknownTypesAreRefusedNamingTheFile) {
  const CylindricalVolume v = volume({"intensity"}, 3);
  const fs::path ff = dir_ / "v.nrrd", cf = dir_ / "c.nrrd", bad = dir_ / "bad.nrrd";
  write_nrrd_fields(ff, v, 0, NrrdEncoding::raw);
  write_nrrd_coverage(cf, v, 0, NrrdEncoding::raw);
  std::string h = header_and_data(ff).first;
  h.replace(h.find("type: float"), 11, "type: double");
  std::string data;
  for (std::size_t s = 0; s < v.grid().sample_count(); ++s)
    data += stored<double>(s == 17 ? 1e300 : 1.0, std::endian::native == std::endian::big);
  spit(bad, h + data);
  std::string msg = expect_read_error(bad, cf);
  EXPECT_NE(msg.find(bad.string() + ": value 1e+300 at sample 17 does not fit the float"),
            std::string::npos)
      << msg;
  h.replace(h.find("type: double"), 12, "type: quad");
  spit(bad, h + data);
  msg = expect_read_error(bad, cf);
  EXPECT_NE(msg.find(bad.string() + ": NRRD type 'quad' is not supported"), std::string::npos)
      << msg;
  // A volume file where the coverage mask belongs.
  msg = expect_read_error(ff, ff);
  EXPECT_NE(msg.find(ff.string() + ": NRRD type is 'float', expected 'uchar' for a coverage mask"),
            std::string::npos)
      << msg;
}

// Windows tools write CRLF line ends: the header's lines and its blank line end in "\r\n", and
// the data starts after the last of them.
TEST_F(NrrdTest, CrlfHeadersReadAsLfHeadersDo) {
  for (const auto encoding : {NrrdEncoding::raw, NrrdEncoding::gzip}) {
    const CylindricalVolume v = volume({"absorption", "emission"}, 11);
    const fs::path vf = dir_ / "v.nrrd", cf = dir_ / "c.nrrd";
    write_nrrd_fields(vf, v, 2, encoding);
    write_nrrd_coverage(cf, v, 2, encoding);
    for (const fs::path& p : {vf, cf}) {
      auto [header, data] = header_and_data(p);
      std::string crlf;
      for (const char c : header) crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
      spit(p, crlf + data);
    }
    expect_equal(v, read_cylindrical_nrrd(vf, cf).volume);
  }
}

// gzip data may be several members one after another (gzip's concatenation, pigz, bgzip): all
// are read. Bytes after the last member that are not another member are refused, naming the
// file, as is a further member that holds more than the header says.
TEST_F(NrrdTest, MultiMemberGzipIsReadAndTrailingGarbageRefused) {
  const CylindricalVolume v = volume({"intensity"}, 13);
  const fs::path vf = dir_ / "v.nrrd", cf = dir_ / "c.nrrd", raw = dir_ / "raw.nrrd";
  write_nrrd_coverage(cf, v, 0, NrrdEncoding::raw);
  write_nrrd_fields(vf, v, 0, NrrdEncoding::gzip);
  write_nrrd_fields(raw, v, 0, NrrdEncoding::raw);
  const std::string header = header_and_data(vf).first;
  const std::string data = header_and_data(raw).second;
  const std::string one_member = header_and_data(vf).second;
  // Three members of uneven sizes, one of them empty.
  spit(vf, header + gzip_member(data.substr(0, 1001)) + gzip_member("") +
               gzip_member(data.substr(1001)));
  expect_equal(v, read_cylindrical_nrrd(vf, cf).volume);

  for (const auto& [tail, needle] : std::vector<std::pair<std::string, std::string>>{
           {"GARBAGE", "gzip data is followed by 7 bytes that are not gzip data"},
           {std::string(16, '\0'), "gzip data is followed by 16 bytes that are not gzip data"},
           {gzip_member("more"), "gzip data holds more than the header's"}}) {
    spit(vf, header + one_member + tail);
    const std::string msg = expect_read_error(vf, cf);
    EXPECT_NE(msg.find(vf.string() + ": " + needle), std::string::npos) << msg;
  }
}

// A volume read from a file names it in later errors about its fields (a renderer asking for
// absorption in an intensity volume).
TEST_F(NrrdTest, AMissingFieldIsReportedWithTheFile) {
  const CylindricalVolume v = volume({"intensity"}, 3);
  const fs::path vf = dir_ / "v.nrrd", cf = dir_ / "c.nrrd";
  write_nrrd_fields(vf, v, 0, NrrdEncoding::raw);
  write_nrrd_coverage(cf, v, 0, NrrdEncoding::raw);
  const CylindricalNrrd read = read_cylindrical_nrrd(vf, cf);
  try {
    read.volume.field_index("absorption");
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()),
              vf.string() + ": volume has no field 'absorption' (it has: intensity)");
  }
}

// A spacing key that is zero or subnormal is reported as that key, not as a later symptom.
TEST_F(NrrdTest, ATinySpacingNamesItsKey) {
  const CylindricalVolume v = volume({"intensity"}, 3);
  const fs::path vf = dir_ / "v.nrrd", cf = dir_ / "c.nrrd";
  write_nrrd_fields(vf, v, 0, NrrdEncoding::raw);
  write_nrrd_coverage(cf, v, 0, NrrdEncoding::raw);
  const std::string good = slurp(vf);
  for (const auto& [key, value] : std::vector<std::pair<std::string, std::string>>{
           {"echo4d_dr_mm", "0.45"}, {"echo4d_dy_mm", "0.9"}})
    for (const std::string tiny : {"4e-320", "0", "-1"}) {
      std::string s = good;
      s.replace(s.find(key + ":=" + value), key.size() + 2 + value.size(), key + ":=" + tiny);
      spit(vf, s);
      const std::string msg = expect_read_error(vf, cf);
      EXPECT_NE(msg.find(vf.string() + ": " + key + " '" + tiny +
                         "' is not a spacing echo4d accepts (at least 1e-6 mm)"),
                std::string::npos)
          << msg;
    }
}

// Peak resident memory of this process so far (bytes).
std::size_t peak_rss() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<std::size_t>(usage.ru_maxrss) * 1024;
}

// A small file whose header claims a large volume is refused before anything is allocated; sizes
// whose product overflows, and a geometry whose squares would overflow, are refused too.
TEST_F(NrrdTest, HeadersClaimingHugeOrOverflowingVolumesAreRefusedBeforeAllocating) {
  const CylindricalVolume v = volume({"intensity"}, 3);
  const fs::path vf = dir_ / "v.nrrd", cf = dir_ / "c.nrrd", bad = dir_ / "bad.nrrd";
  write_nrrd_fields(vf, v, 2, NrrdEncoding::raw);
  write_nrrd_coverage(cf, v, 2, NrrdEncoding::raw);
  const std::string header = slurp(vf).substr(0, read_nrrd_header(vf).data_offset);
  const std::string sizes = "sizes: " + std::to_string(v.grid().nr) + " " +
                            std::to_string(v.grid().ny) + " " + std::to_string(v.grid().nphi);
  ASSERT_NE(header.find(sizes), std::string::npos) << header;
  const std::string coverage_header = slurp(cf).substr(0, read_nrrd_header(cf).data_offset);
  ASSERT_NE(coverage_header.find(sizes), std::string::npos) << coverage_header;
  const fs::path bad_coverage = dir_ / "bad_coverage.nrrd";
  // Both files claim nr x ny x nphi samples and hold four bytes of data.
  const auto claim = [&](const std::string& nr, const std::string& ny,
                         const std::string& nphi = "8") {
    for (const auto& [path, h] :
         {std::pair{bad, header}, std::pair{bad_coverage, coverage_header}}) {
      std::string text = h;
      text.replace(text.find(sizes), sizes.size(), "sizes: " + nr + " " + ny + " " + nphi);
      text.replace(text.find("echo4d_nphi:=8"), 14, "echo4d_nphi:=" + nphi);
      spit(path, text + "tiny");
    }
  };
  const std::size_t before = peak_rss();
  // 3000 x 3000 x 8 floats claimed (288 MB with the coverage), four bytes present: the raw
  // length is checked before the volume exists.
  claim("3000", "3000");
  std::string msg = expect_read_error(bad, bad_coverage);
  EXPECT_NE(msg.find("data is truncated"), std::string::npos) << msg;
  EXPECT_NE(msg.find(bad.string()), std::string::npos) << msg;
  // 2^21 x 2^20 x 2^24: each axis in range, the geometry within 1 km, and the product (2^65
  // samples) beyond 64 bits: refused by the budget, not wrapped around to a small size.
  claim("2097152", "1048576", "16777216");
  msg = expect_read_error(bad, bad_coverage);
  EXPECT_NE(msg.find("more than the"), std::string::npos) << msg;
  EXPECT_NE(msg.find("ECHO4D_VOLUME_BUDGET"), std::string::npos) << msg;
  // Neither allocated anything like the claimed volume.
  EXPECT_LT(peak_rss() - before, std::size_t(64) << 20);

  // Geometry: a spacing whose squares overflow (r² at 1e155 mm), or one below a nanometre.
  for (const auto& [value, needle] : std::vector<std::pair<std::string, std::string>>{
           {"1e155", "beyond"}, {"1e-300", "at least"}}) {
    std::string g = slurp(vf);
    g.replace(g.find("echo4d_dr_mm:=0.45"), 18, "echo4d_dr_mm:=" + value);
    spit(bad, g);
    msg = expect_read_error(bad, cf);
    EXPECT_NE(msg.find(needle), std::string::npos) << value << ": " << msg;
  }
  // The same limits hold for a volume made in memory (the sorter's, a .vti's).
  CylindricalGrid far = v.grid();
  far.dr = 1e155;
  EXPECT_THROW(CylindricalVolume(far, {"intensity"}), InputError);
  EXPECT_THROW(grid::RectVolume({2, 2, 2}, Eigen::Vector3d(1e300, 0, 0), Eigen::Vector3d(1, 1, 1)),
               InputError);
  EXPECT_THROW(grid::RectVolume({2, 2, 2}, Eigen::Vector3d::Zero(), Eigen::Vector3d(1e-9, 1, 1)),
               InputError);
}

TEST_F(NrrdTest, FailedWriteLeavesNothingAndKeepsTheOldFile) {
  const CylindricalVolume v = volume({"intensity"}, 3);
  EXPECT_THROW(write_nrrd_fields(dir_ / "no_such_dir" / "v.nrrd", v, 0, NrrdEncoding::raw),
               InputError);
  EXPECT_FALSE(fs::exists(dir_ / "no_such_dir"));
  // Overwriting replaces the whole file (the new phase is what reads back).
  write_nrrd_fields(dir_ / "v.nrrd", v, 0, NrrdEncoding::gzip);
  write_nrrd_fields(dir_ / "v.nrrd", v, 1, NrrdEncoding::raw);
  EXPECT_EQ(read_nrrd_header(dir_ / "v.nrrd").keys.at("echo4d_phase"), "1");
  EXPECT_EQ(fs::file_size(dir_ / "v.nrrd"),
            read_nrrd_header(dir_ / "v.nrrd").data_offset + v.grid().sample_count() * 4);
}

}  // namespace
}  // namespace echo4d::grid
