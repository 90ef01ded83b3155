// Runs the panels' renders off the GUI thread and never lets stale work hold the window up.
// One worker thread takes jobs in priority order (previews first, then the images on screen,
// then prefetched phases) and runs each render on the OpenMP pool of the image driver, which
// uses every core. Each panel (a "slot") has at most one job of each priority: a newer request
// cancels the older (its CancelToken is set; the renderer notices within a row and returns
// nothing). Results come back as queued signals on the GUI thread; final images go into the
// byte-bounded cache first, so a second look at the same view is free.
#pragma once

#include <QObject>
#include <QString>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>

#include "app/workstation/core/lru_cache.h"
#include "app/workstation/core/view_render.h"

namespace echo4d::workstation {

class RenderService : public QObject {
  Q_OBJECT

 public:
  enum class Priority { preview = 0, visible = 1, prefetch = 2 };

  explicit RenderService(QObject* parent = nullptr);
  ~RenderService() override;  // cancels everything and joins the worker

  // The open study. Cancels every job and empties both caches.
  void setSource(std::shared_ptr<const StudySource> source);
  const std::shared_ptr<const StudySource>& source() const { return source_; }

  // Queues a render of `view` for panel `slot`, cancelling the slot's earlier job of the same
  // priority. A final view already in the cache is answered at once (imageReady is emitted
  // before this returns, and 0 is returned). Otherwise returns the job's ticket (> 0).
  std::uint64_t submit(int slot, const ViewSpec& view, Stage stage, Priority priority);
  // Cancels the slot's jobs (of every priority, or of one).
  void cancel(int slot);
  void cancel(int slot, Priority priority);
  void cancelAll();
  // Jobs queued or running (for tests, playback and the benchmarks).
  int pending() const;
  int pending(int slot, Priority priority) const;

  // Final images, by ViewSpec::key(); GUI thread only.
  LruCache<ViewImage>& cache() { return cache_; }
  const LruCache<ViewImage>& cache() const { return cache_; }
  std::size_t sceneBytes() const { return scenes_.bytes(); }
  void setCacheCapacity(std::size_t bytes) { cache_.set_capacity(bytes); }

 signals:
  void imageReady(int slot, quint64 ticket, std::shared_ptr<const echo4d::workstation::ViewImage>,
                  echo4d::workstation::Stage stage);
  void renderFailed(int slot, quint64 ticket, QString message);
  // A job that was cancelled ended (it delivered nothing).
  void jobCancelled(int slot, quint64 ticket);
  // Rows done of the running job, in [0, 1].
  void progress(int slot, quint64 ticket, double fraction);
  void idle();  // the queue ran empty

 private:
  struct Job {
    std::uint64_t ticket = 0;
    int slot = 0;
    Priority priority = Priority::visible;
    Stage stage = Stage::final;
    ViewSpec view;
    std::shared_ptr<render::CancelToken> cancel = std::make_shared<render::CancelToken>();
  };
  void run();
  void execute(const Job& job, const std::shared_ptr<const StudySource>& source);

  std::shared_ptr<const StudySource> source_;  // GUI thread's copy
  LruCache<ViewImage> cache_{std::size_t{1} << 30};
  SceneStore scenes_;

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<Job> queue_;
  std::deque<Job> running_;  // at most one; a deque so cancel() finds it like a queued one
  std::shared_ptr<const StudySource> worker_source_;
  std::uint64_t next_ticket_ = 1;
  bool stopping_ = false;
  std::thread worker_;
};

}  // namespace echo4d::workstation

Q_DECLARE_METATYPE(std::shared_ptr<const echo4d::workstation::ViewImage>)
Q_DECLARE_METATYPE(echo4d::workstation::Stage)
