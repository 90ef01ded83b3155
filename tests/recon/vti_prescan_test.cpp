// The .vti binary headers and array attributes are checked before VTK's reader allocates for
// them (recon/grid/vti_prescan.h): every variant VTK writes still reads, and headers claiming
// more than the file holds are refused quickly, without the allocation (a fuzzed 1 KB file
// made VTK allocate 6.4 GB).
#include "recon/grid/vti_prescan.h"

#include <gtest/gtest.h>
#include <vtkDoubleArray.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkXMLImageDataWriter.h>

#include <cstdint>
#include <string>

#include "recon/grid/rect_volume.h"
#include "render/util/error.h"
#include "tests/scratch_dir.h"

namespace echo4d::grid {
namespace {

using echo4d::testing::ScratchDir;
namespace fs = std::filesystem;

struct Variant {
  int mode;  // 0 ascii, 1 binary (inline base64), 2 appended base64, 3 appended raw
  bool compressed;
  bool uint64_headers;
  std::string name() const {
    return "mode" + std::to_string(mode) + (compressed ? "_zlib" : "_none") +
           (uint64_headers ? "_u64" : "_u32");
  }
};

// 5 x 4 x 3 samples; absorption i/10, emission 2 - i/100.
fs::path write_variant(const fs::path& dir, const Variant& v) {
  vtkNew<vtkImageData> image;
  image->SetDimensions(5, 4, 3);
  vtkNew<vtkDoubleArray> sigma, emission;
  sigma->SetName("absorption");
  emission->SetName("emission");
  for (vtkIdType i = 0; i < image->GetNumberOfPoints(); ++i) {
    sigma->InsertNextValue(static_cast<double>(i) / 10);
    emission->InsertNextValue(2 - static_cast<double>(i) / 100);
  }
  image->GetPointData()->AddArray(sigma);
  image->GetPointData()->AddArray(emission);
  vtkNew<vtkXMLImageDataWriter> writer;
  const fs::path file = dir / (v.name() + ".vti");
  writer->SetFileName(file.c_str());
  writer->SetInputData(image);
  if (v.mode == 0) writer->SetDataModeToAscii();
  if (v.mode == 1) writer->SetDataModeToBinary();
  if (v.mode >= 2) writer->SetDataModeToAppended();
  writer->SetEncodeAppendedData(v.mode == 2);
  if (v.compressed)
    writer->SetCompressorTypeToZLib();
  else
    writer->SetCompressorTypeToNone();
  if (v.uint64_headers)
    writer->SetHeaderTypeToUInt64();
  else
    writer->SetHeaderTypeToUInt32();
  EXPECT_EQ(writer->Write(), 1);
  return file;
}

std::string slurp(const fs::path& p) {
  return echo4d::testing::read_file(p);
}
void spit(const fs::path& p, const std::string& s) {
  std::ofstream(p, std::ios::binary | std::ios::trunc) << s;
}

std::string refusal(const fs::path& file) {
  try {
    read_vti(file);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// Where the first appended array's header starts (after "<AppendedData ...>", white space and
// the '_' marker).
std::size_t appended_start(const std::string& text) {
  return text.find('_', text.find('>', text.find("<AppendedData"))) + 1;
}

TEST(VtiArrays, EveryVariantVtkWritesStillReads) {
  ScratchDir dir("vti_arrays");
  for (int mode = 0; mode < 4; ++mode)
    for (bool compressed : {false, true})
      for (bool u64 : {false, true}) {
        const Variant v{mode, compressed, u64};
        const RectVolume volume = read_vti(write_variant(dir.path(), v));
        ASSERT_EQ(volume.sample_count(), 60u) << v.name();
        EXPECT_EQ(volume.sigma_values()[59], 5.9) << v.name();
        EXPECT_EQ(volume.emission_values()[59], 2 - 0.59) << v.name();
      }
}

TEST(VtiArrays, ACompressionHeaderClaimingMoreThanTheFileIsRefusedBeforeVtkAllocates) {
  ScratchDir dir("vti_arrays");
  const fs::path file = write_variant(dir.path(), {3, true, false});
  const std::string good = slurp(file);
  const std::size_t header = appended_start(good);
  const auto patched = [&](std::size_t word, std::uint32_t value) {
    std::string text = good;
    for (int b = 0; b < 4; ++b)
      text[header + 4 * word + b] = static_cast<char>((value >> (8 * b)) & 0xff);
    spit(file, text);
    return refusal(file);
  };
  // The block count (1.6e9 blocks: VTK allocated 6.4 GB for their sizes) and the last block's
  // size make the total disagree with the extent, which the exact count refuses
  // (RectVolume.AppendedArraysMustHoldExactlyTheValuesTheExtentNeeds); a block size of 4 GB
  // with one block keeps the total right, and only the allocation bound refuses it.
  for (const auto& [word, value] :
       {std::pair<std::size_t, std::uint32_t>{0, 1600000000u}, {2, 4000000000u}}) {
    const std::string what = patched(word, value);
    EXPECT_EQ(what.rfind(file.string() + ": DataArray 'absorption'", 0), 0u)
        << "word " << word << ": " << what;
  }
  const std::string what = patched(1, 4000000000u);
  EXPECT_NE(what.find(file.string() + ": a DataArray's compression header (1 blocks of "
                                      "4000000000 bytes)"),
            std::string::npos)
      << what;
  // The marker: VTK takes the first character that is not white space for it, whatever it is,
  // and reads every header one byte off.
  std::string text = good;
  text[header - 1] = ',';
  spit(file, text);
  EXPECT_EQ(refusal(file).rfind(file.string() + ": ", 0), 0u) << refusal(file);
}

// VTK allocates each block's compressed size (a header word after the three standard ones)
// before reading the block: a fuzzed file claiming 3.9 GB for one block of a 1 KB file
// (tests/data/fuzz/vti/regression-block-compressed-size).
TEST(VtiArrays, ABlockCompressedSizeLargerThanTheFileIsRefused) {
  ScratchDir dir("vti_arrays");
  const fs::path file = write_variant(dir.path(), {3, true, false});
  std::string text = slurp(file);
  const std::size_t header = appended_start(text);
  const std::uint32_t huge = 3857049061u;
  for (int b = 0; b < 4; ++b) text[header + 12 + b] = static_cast<char>((huge >> (8 * b)) & 0xff);
  spit(file, text);
  EXPECT_NE(refusal(file).find("gives block 0 a compressed size of 3857049061 bytes"),
            std::string::npos)
      << refusal(file);
}

// The attributes are read by VTK's own XML parser, so white space other than a blank between
// them (legal XML) changes nothing: the file still reads, and a header claiming too much is
// still refused. A scanner looking for ' name="' missed a tab-separated header_type="UInt64"
// and read the block count as a 32-bit word, while VTK read 2^62 blocks and threw.
TEST(VtiArrays, AttributesSeparatedByTabsAndNewlinesAreReadAsVtkReadsThem) {
  ScratchDir dir("vti_arrays");
  const fs::path file = write_variant(dir.path(), {3, true, true});
  std::string good = slurp(file);
  for (const char* name : {" header_type=", " compressor=", " offset=", " format="})
    for (std::size_t at = good.find(name); at != std::string::npos; at = good.find(name, at + 1))
      good[at] = name[1] == 'h' ? '\t' : '\n';
  spit(file, good);
  const RectVolume volume = read_vti(file);
  EXPECT_EQ(volume.sigma_values()[59], 5.9);
  std::string text = good;
  const std::size_t header = appended_start(text);
  for (int b = 0; b < 8; ++b) text[header + b] = b == 7 ? '\x40' : '\0';  // 2^62 blocks
  spit(file, text);
  EXPECT_EQ(refusal(file).rfind(file.string() + ": DataArray 'absorption' (appended) holds", 0), 0u)
      << refusal(file);
}

// VTK reads an array from the appended data whenever it has an `offset`, whatever its format
// says (a fuzzed format="appelded" made it allocate 16 GB past a check that trusted the format;
// tests/data/fuzz/vti/regression-appended-with-unknown-format).
TEST(VtiArrays, AnArrayWithAnOffsetIsCheckedAsAppendedWhateverItsFormat) {
  ScratchDir dir("vti_arrays");
  const fs::path file = write_variant(dir.path(), {3, true, false});
  std::string text = slurp(file);
  for (std::size_t at = text.find("format=\"appended\""); at != std::string::npos;
       at = text.find("format=\"appended\"", at + 1))
    text.replace(at, 17, "format=\"appelded\"");
  const std::size_t header = appended_start(text);
  const std::uint32_t huge = 4000000000u;
  for (int b = 0; b < 4; ++b) text[header + 4 + b] = static_cast<char>((huge >> (8 * b)) & 0xff);
  spit(file, text);
  EXPECT_NE(refusal(file).find("compression header (1 blocks of 4000000000 bytes)"),
            std::string::npos)
      << refusal(file);
}

// VTK decodes appended data as base64 unless the encoding is exactly "raw": raw bytes under any
// other encoding are refused, not read.
TEST(VtiArrays, AppendedDataIsBase64UnlessTheEncodingIsRaw) {
  ScratchDir dir("vti_arrays");
  const fs::path file = write_variant(dir.path(), {3, true, false});
  std::string text = slurp(file);
  const std::size_t encoding = text.find("encoding=\"raw\"");
  ASSERT_NE(encoding, std::string::npos);
  text.replace(encoding, 14, "encoding=\"rax\"");
  spit(file, text);
  EXPECT_EQ(refusal(file).rfind(file.string() + ": ", 0), 0u) << refusal(file);
}

TEST(VtiArrays, AnUncompressedHeaderClaimingMoreThanTheArrayIsRefused) {
  ScratchDir dir("vti_arrays");
  const fs::path file = write_variant(dir.path(), {3, false, true});
  std::string text = slurp(file);
  const std::size_t header = appended_start(text);
  for (int b = 0; b < 8; ++b) text[header + b] = b == 4 ? '\x01' : '\0';  // 2^32 bytes
  spit(file, text);
  EXPECT_NE(refusal(file).find("holds 4294967296 bytes"), std::string::npos) << refusal(file);
}

// Arrays outside PointData and CellData (FieldData) have no extent to be counted against: their
// NumberOfTuples and NumberOfComponents are held to the volume budget before VTK allocates.
TEST(VtiArrays, FieldDataCountsAreCheckedAgainstTheBudget) {
  ScratchDir dir("vti_arrays");
  const fs::path file = write_variant(dir.path(), {0, false, false});
  const std::string good = slurp(file);
  const auto with = [&](const std::string& attributes) {
    std::string text = good;
    text.insert(text.find("<Piece"), "<FieldData><DataArray type=\"Float64\" Name=\"f\" " +
                                         attributes +
                                         " format=\"ascii\">1</DataArray></FieldData>");
    spit(file, text);
    return refusal(file);
  };
  EXPECT_NE(with("NumberOfTuples=\"100000000000000\"").find("more than the"), std::string::npos);
  EXPECT_NE(with("NumberOfTuples=\"1\" NumberOfComponents=\"100000000000\"").find("more than the"),
            std::string::npos);
  EXPECT_NE(with("NumberOfTuples=\"1\" NumberOfComponents=\"0\"").find("NumberOfComponents=\"0\""),
            std::string::npos);
  EXPECT_NE(with("NumberOfTuples=\"-3\"").find("is not a count"), std::string::npos);
}

}  // namespace
}  // namespace echo4d::grid
