// VTK's error and warning reports as one line a user can read next to echo4d's own message.
#pragma once

#include <string>

namespace echo4d::grid {

// "ERROR: In ./IO/XML/vtkXMLReader.cxx, line 521\nvtkXMLImageDataReader (0x55c8...): Error
// parsing input file.\n\n" (with ANSI colour codes when it went through VTK's logger) becomes
// "vtkXMLImageDataReader: Error parsing input file.": no source location, no object address,
// no colour, only the message's first line (VTK's pipeline reports follow it with a dump of the
// request's information keys). "" if nothing is left.
std::string vtk_message_line(const std::string& text);

}  // namespace echo4d::grid
