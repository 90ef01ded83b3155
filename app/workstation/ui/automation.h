// What the automation flags write once every panel is final: the whole window as a PNG
// (--screenshot), and the panels' images side by side with their labels (--export-layout; the
// comparison's montage drawing, render::write_montage, at the panels' shared white). Both are
// written to a temporary name and renamed, so a failed run leaves no half-written file.
#pragma once

#include <filesystem>

namespace echo4d::workstation {

class MainWindow;

void write_screenshot(MainWindow& window, const std::filesystem::path& path);
void write_panel_layout(const MainWindow& window, const std::filesystem::path& path);

}  // namespace echo4d::workstation
