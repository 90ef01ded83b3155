#include "recon/grid/vtk_messages.h"

#include <regex>

namespace echo4d::grid {

std::string vtk_message_line(const std::string& text) {
  static const std::regex colour("\x1b\\[[0-9;]*[A-Za-z]");
  static const std::regex address(" ?\\(0x[0-9a-fA-F]+\\)");
  const std::string plain = std::regex_replace(text, colour, "");
  std::size_t start = 0;
  while (start < plain.size()) {
    std::size_t end = plain.find('\n', start);
    if (end == std::string::npos) end = plain.size();
    const std::string line = plain.substr(start, end - start);
    const bool location = line.rfind("ERROR: In ", 0) == 0 || line.rfind("Warning: In ", 0) == 0 ||
                          line.rfind("Generic Warning: In ", 0) == 0;
    if (!location && line.find_first_not_of(" \t\r") != std::string::npos)
      return std::regex_replace(line, address, "");
    start = end + 1;
  }
  return "";
}

}  // namespace echo4d::grid
