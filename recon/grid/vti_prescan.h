// A .vti checked before VTK's reader reads it: everything that reader takes on trust.
//
// VTK's XML reader allocates what a file claims before it finds out whether the file holds it:
// the WholeExtent, a field array's NumberOfTuples and NumberOfComponents, and the binary headers
// in front of each array (an uncompressed array's byte count; a compressed one's block count,
// block sizes and each block's compressed size). A fuzzed 1 KB file made it allocate 6.4 GB.
// It also reads wrong files as if they were right: a Piece smaller than the WholeExtent leaves
// samples uninitialised, unparsable Spacing becomes 1, an array with more values than the extent
// is cut short. prescan_vti refuses all of these with a message naming the file.
//
// The XML is parsed by VTK's own parser (vtkXMLDataParser), so every attribute, offset and data
// position is what the reader will use; only the binary headers are read here, from the same
// positions and with the same decoding as the reader's (base64 in groups of four characters, no
// white space skipped). A hand-written attribute scanner differed from expat on white space and
// defaults, and let a fuzzed file through.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace echo4d::grid {

// Throws InputError naming `path` unless the file is ImageData VTK can read within the volume
// budget: elements nested at most 64 deep; one Piece equal to the WholeExtent; Origin and Spacing
// three finite numbers; every DataArray within the budget, PointData and CellData arrays holding
// exactly the extent's points or cells times their components, and every binary header one the
// file can hold. A file VTK's parser cannot parse is left to the reader to report.
void prescan_vti(const std::filesystem::path& path);

// Bytes of one value of a VTK XML DataArray type ("Float64": 8), 0 for a type not sized here.
std::size_t vtk_type_bytes(const std::string& type);

// The first `bytes` bytes (fewer if the text ends or stops decoding) that base64 `text` encodes,
// decoded as VTK's base64 stream does: four characters at a time, no white space skipped, ending
// at the first group that does not decode to three bytes.
std::vector<unsigned char> decode_base64_prefix(const std::string& text, std::size_t bytes);

// Up to `count` words of `word_size` bytes (a VTK binary header: UInt32 or UInt64) from the
// start of `bytes`, in the file's byte order; fewer if `bytes` is too short.
std::vector<std::uint64_t> vti_header_words(const std::vector<unsigned char>& bytes,
                                            std::size_t word_size, std::size_t count,
                                            bool big_endian);

}  // namespace echo4d::grid
