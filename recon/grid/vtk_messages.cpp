#include "recon/grid/vtk_messages.h"

#include <cctype>

namespace echo4d::grid {

namespace {

// Without ANSI colour sequences: ESC '[' digits and ';' up to the final letter. (By hand, not
// std::regex: GCC 12 warns falsely inside <regex> under the sanitizer build's -O2, and -Werror
// makes that an error.)
std::string without_colour(const std::string& text) {
  std::string out;
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '\x1b' && i + 1 < text.size() && text[i + 1] == '[') {
      std::size_t j = i + 2;
      while (j < text.size() &&
             (std::isdigit(static_cast<unsigned char>(text[j])) || text[j] == ';'))
        ++j;
      if (j < text.size() && std::isalpha(static_cast<unsigned char>(text[j]))) {
        i = j;
        continue;
      }
    }
    out += text[i];
  }
  return out;
}

// Without object addresses: " (0x55c8...)" and "(0x55c8...)".
std::string without_addresses(const std::string& line) {
  std::string out;
  for (std::size_t i = 0; i < line.size(); ++i) {
    if (line.compare(i, 3, "(0x") == 0) {
      std::size_t j = i + 3;
      while (j < line.size() && std::isxdigit(static_cast<unsigned char>(line[j]))) ++j;
      if (j > i + 3 && j < line.size() && line[j] == ')') {
        if (!out.empty() && out.back() == ' ') out.pop_back();
        i = j;
        continue;
      }
    }
    out += line[i];
  }
  return out;
}

}  // namespace

std::string vtk_message_line(const std::string& text) {
  const std::string plain = without_colour(text);
  std::size_t start = 0;
  while (start < plain.size()) {
    std::size_t end = plain.find('\n', start);
    if (end == std::string::npos) end = plain.size();
    const std::string line = plain.substr(start, end - start);
    const bool location = line.rfind("ERROR: In ", 0) == 0 || line.rfind("Warning: In ", 0) == 0 ||
                          line.rfind("Generic Warning: In ", 0) == 0;
    if (!location && line.find_first_not_of(" \t\r") != std::string::npos)
      return without_addresses(line);
    start = end + 1;
  }
  return "";
}

}  // namespace echo4d::grid
