#include "app/workstation/ui/automation.h"

#include <QImage>
#include <QPixmap>
#include <vector>

#include "app/workstation/ui/main_window.h"
#include "render/image_io.h"
#include "render/montage.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"

namespace echo4d::workstation {

void write_screenshot(MainWindow& window, const std::filesystem::path& path) {
  const QImage shot = window.grab().toImage();
  write_file_atomically(path, [&](const std::filesystem::path& tmp) {
    if (!shot.save(QString::fromStdString(tmp.string()), "PNG"))
      throw InputError(path.string() + ": cannot write PNG");
  });
}

void write_panel_layout(const MainWindow& window, const std::filesystem::path& path) {
  std::vector<render::MontageTile> tiles;
  // A panel that shows a notice instead of an image (a method without cut-away support) is a
  // black tile captioned with the notice.
  std::vector<render::Image> blanks;
  blanks.reserve(static_cast<std::size_t>(window.panelCount()));
  for (int i = 0; i < window.panelCount(); ++i) {
    const ViewCanvas* canvas = window.panel(i)->canvas();
    render::MontageTile tile;
    if (!canvas->image() && !canvas->notice().isEmpty()) {
      const ViewSpec view = window.viewFor(i, window.timeline().phase());
      blanks.emplace_back(view.width, view.height).add_layer("estimate");
      tile.image = &blanks.back();
      tile.scale = 1;
      tile.caption = view.method;
      tile.subcaption = canvas->notice().toStdString();
      tiles.push_back(tile);
      continue;
    }
    ECHO4D_CHECK(canvas->image() != nullptr);
    const QStringList lines = canvas->label().split('\n');
    tile.image = &canvas->image()->image;
    tile.scale = canvas->white();
    tile.caption = lines.value(0).toStdString();
    // OpenCV's captions are ASCII.
    tile.subcaption = lines.value(1).replace(QChar(0x00b1), "+-").toStdString();
    tiles.push_back(tile);
  }
  const int columns = window.panelCount() == 1 ? 1 : 2;
  render::write_montage(path, tiles, columns,
                        "echo4d " + window.service().source()->name() + ", phase " +
                            std::to_string(window.timeline().phase()));
}

}  // namespace echo4d::workstation
