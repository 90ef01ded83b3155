// VTK's reports as one readable line (recon/grid/vtk_messages.h): source locations, object
// addresses and ANSI colour codes removed, only the message's first line kept.
#include "recon/grid/vtk_messages.h"

#include <gtest/gtest.h>

namespace echo4d::grid {
namespace {

TEST(VtkMessages, OneReadableLinePerReport) {
  EXPECT_EQ(vtk_message_line("ERROR: In ./IO/XML/vtkXMLReader.cxx, line 521\n"
                             "vtkXMLImageDataReader (0x55c840637e60): Error parsing input file.  "
                             "ReadXMLInformation aborting.\n\n"),
            "vtkXMLImageDataReader: Error parsing input file.  ReadXMLInformation aborting.");
  // Through VTK's logger: colour codes around the text.
  EXPECT_EQ(
      vtk_message_line("\x1b[0m\x1b[31m2026-12-24 (33.065s) vtkXMLDataParser.cxx:889 ERR| "
                       "vtkXMLDataParser (0x55fc3ed2ebb0): ReadCompressionHeader failed.\x1b[0m"),
      "2026-12-24 (33.065s) vtkXMLDataParser.cxx:889 ERR| vtkXMLDataParser: "
      "ReadCompressionHeader failed.");
  // A pipeline report: its first line only, without the addresses.
  EXPECT_EQ(vtk_message_line("ERROR: In x.cxx, line 1\nvtkCompositeDataPipeline (0x1): Algorithm "
                             "vtkXMLImageDataReader(0xabc) returned failure for request: "
                             "vtkInformation (0x2)\n  Debug: Off\n"),
            "vtkCompositeDataPipeline: Algorithm vtkXMLImageDataReader returned failure for "
            "request: vtkInformation");
  EXPECT_EQ(vtk_message_line("Warning: In a.cxx, line 3\n\n"), "");
  EXPECT_EQ(vtk_message_line("a (0xZZ) stays"), "a (0xZZ) stays");
}

}  // namespace
}  // namespace echo4d::grid
