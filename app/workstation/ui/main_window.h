// The workstation's window: 1 to 4 panels side by side (each its own method, sharing the study,
// the phase and, unless unlinked, the camera), the timeline, the classification dock, menus and
// a status bar. It decides what each panel needs (a preview while the view moves, the final
// image when it settles, the next phase ahead of the clock) and asks the RenderService for it;
// it never renders on the GUI thread.
#pragma once

#include <QLabel>
#include <QMainWindow>
#include <QTimer>
#include <array>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "app/workstation/core/orbit_camera.h"
#include "app/workstation/core/render_service.h"
#include "app/workstation/core/timeline.h"
#include "app/workstation/ui/controls.h"
#include "app/workstation/ui/ekg_strip_widget.h"
#include "app/workstation/ui/view_panel.h"
#include "app/workstation/ui/volume_plot.h"

class QGridLayout;
class QMenu;
class QAction;

namespace echo4d::workstation {

// How the window starts (the command line's flags; unset values come from the settings or the
// defaults).
struct WindowSetup {
  std::vector<std::string> methods;  // one spec per panel
  std::optional<int> phase;
  std::optional<QSize> render_size;   // fixed render size; unset: each panel's own size
  std::string camera;                 // --camera text
  std::optional<std::string> layout;  // "1x1", "1x2", "2x2"
  std::optional<recon::EchoMapping> mapping;
  bool mip = false;
  render::ClipRegion clip;   // the cut-away the first study opens with (--crop, --clip)
  // --error-view: panels (0-based) that open in an error view; unset kind: the width for a
  // certified method, the difference to the reference otherwise.
  std::vector<std::pair<int, std::optional<PanelView>>> error_views;
  std::optional<int> reference;  // --reference: the panel marked as the reference (0-based)
  bool use_settings = true;  // read and write QSettings (off for tests and scripted runs)
};

class MainWindow : public QMainWindow {
  Q_OBJECT

 public:
  static constexpr int kMaxPanels = 4;

  explicit MainWindow(const WindowSetup& setup, QWidget* parent = nullptr);
  ~MainWindow() override;

  // Shows an opened source (the window's study from now on).
  void setSource(std::shared_ptr<const StudySource> source);
  // Opens PATH on a worker thread; on failure a dialog names the file and the problem and the
  // current study stays open.
  void openPath(const QString& path);

  RenderService& service() { return service_; }
  const RenderService& service() const { return service_; }
  Timeline& timeline() { return timeline_; }
  const Timeline& timeline() const { return timeline_; }
  ViewPanel* panel(int i) const { return panels_[static_cast<std::size_t>(i)]; }
  int panelCount() const { return rows_ * columns_; }
  void setLayoutGrid(int rows, int columns);
  const OrbitCamera& camera(int i) const { return cameras_[static_cast<std::size_t>(i)]; }
  void setCameraLinked(bool linked);
  bool cameraLinked() const { return linked_; }
  // The view panel i asks for at `phase` (its key is the cache key).
  ViewSpec viewFor(int i, int phase) const;
  // Whether every visible panel shows the final image of its current view.
  bool allFinal() const;
  QString statusText() const;
  QLabel* hoverLabel() const { return hover_; }
  // The values under the cursor the hover label shows (none when it is off every image).
  const std::optional<PixelReadout>& hoverReadout() const { return hover_readout_; }
  // The error view (issue 16): what panel i shows (its image, its certified width, or its
  // difference to the reference panel's image), as its header's view box sets it.
  void setPanelView(int i, PanelView view);
  PanelView panelView(int i) const { return panels_[static_cast<std::size_t>(i)]->view(); }
  // The reference the errors are measured against and whose brightest pixel is white: the
  // panel marked (its "reference" box), else the first panel showing a certified image, else
  // the first. setReferencePanel(-1) goes back to that default.
  int referencePanel() const;
  void setReferencePanel(int i);
  // Orbits, zooms or pans panel i's camera (and the others when linked), as the mouse does.
  void orbitCamera(int i, double dx_pixels, double dy_pixels);
  // Measure ▸ Cavity volumes: every phase's cavity volume on a worker thread (the same
  // measurement as `echo4d volumes` with its defaults), shown in the volume dock;
  // volumesMeasured() follows.
  void measureVolumes();
  VolumePlot* volumePlot() const { return volume_plot_; }
  CutAwayDock* cutAwayDock() const { return cut_dock_; }
  EkgStripWidget* ekgStrip() const { return ekg_strip_; }

 signals:
  void allPanelsFinal();
  void sourceChanged();
  void openFailed(QString message);
  void volumesMeasured();

 protected:
  void closeEvent(QCloseEvent* event) override;
  void dragEnterEvent(QDragEnterEvent* event) override;
  void dropEvent(QDropEvent* event) override;

 private:
  enum class Change { interactive, settled };
  void buildMenus();
  void buildShortcuts();
  void refresh(Change change);
  void requestFinal(int i);
  void onImage(int slot, quint64 ticket, const std::shared_ptr<const ViewImage>& image,
               Stage stage);
  void onPhaseChanged(int phase);
  void onPhaseWanted(int phase);
  void resetCamera(OrbitCamera::StandardView view);
  void changeCamera(int i, const std::function<void(OrbitCamera&)>& change);
  void applyMode();
  void updateWhite();
  void updateErrorViews();
  void updateStatus();
  void updateTitle();
  void showHover(int panel, int x, int y);
  void addRecent(const QString& path);
  void rebuildRecentMenu();
  void loadSettings(const WindowSetup& setup);
  void saveSettings() const;
  QSize renderSize(int i) const;
  // Non-empty when panel i's view cannot be rendered as asked (cut_away_refusal): the panel
  // shows this instead of an image.
  std::string refusal(const ViewSpec& view) const;
  std::string defaultSpec(int i) const;

  RenderService service_;
  Timeline timeline_;
  std::array<ViewPanel*, kMaxPanels> panels_{};
  std::array<OrbitCamera, kMaxPanels> cameras_{};
  std::array<std::string, kMaxPanels> composite_specs_, mip_specs_;
  std::array<bool, kMaxPanels> shown_final_{};
  std::array<quint64, kMaxPanels> last_preview_{};  // ticket of the last preview shown
  // Each panel's error field with what it was computed from (recomputed when one changes).
  struct ErrorState {
    std::weak_ptr<const ViewImage> image, reference;
    PanelView kind = PanelView::image;
    double grey = 0;
    std::shared_ptr<const ErrorField> field;
  };
  std::array<ErrorState, kMaxPanels> errors_{};
  int reference_ = -1;  // the marked reference panel; -1: the default rule
  std::optional<PixelReadout> hover_readout_;
  std::vector<std::pair<int, std::optional<PanelView>>> initial_views_;
  QGridLayout* grid_ = nullptr;
  TimelineBar* timeline_bar_ = nullptr;
  EkgStripWidget* ekg_strip_ = nullptr;
  MappingDock* mapping_dock_ = nullptr;
  CutAwayDock* cut_dock_ = nullptr;
  QDockWidget* volume_dock_ = nullptr;
  VolumePlot* volume_plot_ = nullptr;
  std::uint64_t measuring_ = 0;  // the latest measureVolumes request
  QLabel* status_ = nullptr;
  QLabel* hover_ = nullptr;
  QLabel* playback_ = nullptr;
  QMenu* recent_menu_ = nullptr;
  QAction* ortho_action_ = nullptr;
  QAction* link_action_ = nullptr;
  QTimer settle_;  // the view stopped changing: finals
  QTimer resize_;  // panel sizes settled
  QTimer status_timer_;
  int rows_ = 1, columns_ = 2;
  bool linked_ = true;
  bool help_ = false;
  bool use_settings_ = true;
  bool saved_fps_ = false;  // a playback rate came from the settings
  std::optional<QSize> fixed_size_;
  std::string initial_camera_;
  std::optional<int> initial_phase_;
  render::ClipRegion initial_clip_;
  QStringList recent_;
  std::uint64_t opening_ = 0;  // the latest openPath request
};

}  // namespace echo4d::workstation
