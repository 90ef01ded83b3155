// The sizes a .vti's data arrays claim, checked before VTK's reader allocates for them.
//
// VTK's XML reader trusts the binary headers in front of each array: a compressed array's block
// count and block sizes, an uncompressed one's byte count, and the NumberOfComponents and
// NumberOfTuples attributes. A fuzzed 2 KB file whose block count read 1.6e9 made it allocate
// 6.4 GB before noticing that the blocks are not there (tests/data/fuzz/vti/regression-*).
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace echo4d::grid {

// The value of attribute `name` in the XML tag text `tag` (from '<' to before '>'), if present.
std::optional<std::string> xml_attribute(const std::string& tag, const std::string& name);

// Bytes of one value of a VTK XML DataArray type ("Float64": 8), 0 for a type not sized here.
std::size_t vtk_type_bytes(const std::string& type);

// The bytes the leading base64 characters of `text` encode, white space skipped, at most about
// `bytes` of them, stopping at '=' padding (which ends the block a VTK header is encoded in):
// VTK's own decoder.
std::vector<unsigned char> decode_base64_prefix(const std::string& text, std::size_t bytes);

// Up to `count` words of `word_size` bytes (a VTK binary header: UInt32 or UInt64) from the
// start of `bytes`, in the file's byte order; fewer if `bytes` is too short.
std::vector<std::uint64_t> vti_header_words(const std::vector<unsigned char>& bytes,
                                            std::size_t word_size, std::size_t count,
                                            bool big_endian);

// Throws InputError naming `path` unless every <DataArray> in `xml` (the file's XML up to its
// <AppendedData>, if any) claims no more than `points` tuples' worth of its type (a piece's cells
// are fewer than its points), within the volume budget, and, for binary data, a header that the
// file can hold: a block count that fits the file, block sizes no larger than the array, and
// compressed sizes no larger than the file.
void check_vti_arrays(const std::filesystem::path& path, const std::string& xml,
                      std::size_t points);

}  // namespace echo4d::grid
