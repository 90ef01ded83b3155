#include "app/workstation/core/render_service.h"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <QMetaObject>
#include <algorithm>
#include <cerrno>

#include "render/util/error.h"

namespace echo4d::workstation {

RenderService::RenderService(QObject* parent) : QObject(parent) {
  qRegisterMetaType<std::shared_ptr<const ViewImage>>();
  qRegisterMetaType<Stage>();
  worker_ = std::thread([this] { run(); });
}

RenderService::~RenderService() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
    for (Job& j : queue_) j.cancel->cancel();
    for (Job& j : running_) j.cancel->cancel();
  }
  wake_.notify_all();
  worker_.join();
}

void RenderService::setSource(std::shared_ptr<const StudySource> source) {
  cancelAll();
  source_ = std::move(source);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    worker_source_ = source_;
  }
  cache_.clear();
  scenes_.clear();
}

std::uint64_t RenderService::submit(int slot, const ViewSpec& view, Stage stage,
                                    Priority priority) {
  ECHO4D_CHECK(source_ != nullptr);
  if (stage == Stage::final) {
    if (std::shared_ptr<const ViewImage> hit = cache_.find(view.key())) {
      cancel(slot, priority);
      emit imageReady(slot, 0, hit, Stage::final);
      return 0;
    }
  }
  Job job;
  job.slot = slot;
  job.priority = priority;
  job.stage = stage;
  job.view = view;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    // The same view already on its way (a repeated request while it renders): keep that job.
    for (const std::deque<Job>* list : {&queue_, &running_})
      for (const Job& j : *list)
        if (j.slot == slot && j.priority == priority && j.stage == stage &&
            j.view.key() == view.key() && !j.cancel->cancelled())
          return j.ticket;
    // The slot's running job of this priority is cancelled, except a preview: it is done in
    // milliseconds and a slightly stale preview beats none while the view keeps moving.
    if (priority != Priority::preview)
      for (Job& j : running_)
        if (j.slot == slot && j.priority == priority) j.cancel->cancel();
    job.ticket = next_ticket_++;
    // A queued job of the slot and priority is replaced in its place, so panels take turns:
    // with views changing faster than the worker renders, no panel starves behind another.
    auto queued = std::find_if(queue_.begin(), queue_.end(), [&](const Job& j) {
      return j.slot == slot && j.priority == priority;
    });
    if (queued != queue_.end()) {
      queued->cancel->cancel();
      QMetaObject::invokeMethod(
          this, [this, s = queued->slot, t = queued->ticket] { emit jobCancelled(s, t); },
          Qt::QueuedConnection);
      *queued = job;
    } else {
      // Stable by priority: previews first, FIFO within a priority.
      auto at = std::find_if(queue_.begin(), queue_.end(),
                             [&](const Job& j) { return j.priority > priority; });
      queue_.insert(at, job);
    }
  }
  wake_.notify_one();
  return job.ticket;
}

void RenderService::cancel(int slot) {
  for (Priority p : {Priority::preview, Priority::visible, Priority::prefetch}) cancel(slot, p);
}

void RenderService::cancel(int slot, Priority priority) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (Job& j : running_)
    if (j.slot == slot && j.priority == priority) j.cancel->cancel();
  std::deque<Job> kept;
  for (Job& j : queue_) {
    if (j.slot == slot && j.priority == priority) {
      j.cancel->cancel();
      QMetaObject::invokeMethod(
          this, [this, s = j.slot, t = j.ticket] { emit jobCancelled(s, t); },
          Qt::QueuedConnection);
    } else {
      kept.push_back(std::move(j));
    }
  }
  queue_ = std::move(kept);
}

void RenderService::cancelAll() {
  std::lock_guard<std::mutex> lock(mutex_);
  for (Job& j : running_) j.cancel->cancel();
  for (Job& j : queue_) {
    j.cancel->cancel();
    QMetaObject::invokeMethod(
        this, [this, s = j.slot, t = j.ticket] { emit jobCancelled(s, t); }, Qt::QueuedConnection);
  }
  queue_.clear();
}

int RenderService::pending() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(queue_.size() + running_.size());
}

int RenderService::pending(int slot, Priority priority) const {
  std::lock_guard<std::mutex> lock(mutex_);
  int n = 0;
  for (const std::deque<Job>* list : {&queue_, &running_})
    for (const Job& j : *list)
      if (j.slot == slot && j.priority == priority && !j.cancel->cancelled()) ++n;
  return n;
}

void RenderService::run() {
  // The renders yield to the GUI thread: this thread, and the OpenMP team it starts (threads
  // inherit their creator's nice value on Linux), run at a lower priority, so on a loaded
  // machine a repaint or an input event never waits behind a render for its time slice.
  errno = 0;
  if (setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), 10) != 0 && errno != 0)
    errno = 0;  // not allowed to lower it: still correct, only less smooth
  for (;;) {
    Job job;
    std::shared_ptr<const StudySource> source;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      job = queue_.front();
      queue_.pop_front();
      running_.push_back(job);
      source = worker_source_;
    }
    execute(job, source);
    bool empty = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      running_.clear();
      empty = queue_.empty();
    }
    if (empty)
      QMetaObject::invokeMethod(
          this, [this] { emit idle(); }, Qt::QueuedConnection);
  }
}

void RenderService::execute(const Job& job, const std::shared_ptr<const StudySource>& source) {
  const int slot = job.slot;
  const quint64 ticket = job.ticket;
  if (!source || job.cancel->cancelled()) {
    QMetaObject::invokeMethod(
        this, [this, slot, ticket] { emit jobCancelled(slot, ticket); }, Qt::QueuedConnection);
    return;
  }
  render::RenderControl control;
  control.cancel = job.cancel.get();
  // At most ~50 progress signals per render: the GUI thread repaints a bar, not every row.
  std::size_t last_step = 0;
  control.progress = [this, slot, ticket, &last_step](std::size_t done, std::size_t total) {
    const std::size_t step = total ? done * 50 / total : 50;
    if (step == last_step) return;
    last_step = step;
    const double fraction = total ? static_cast<double>(done) / static_cast<double>(total) : 1.0;
    QMetaObject::invokeMethod(
        this, [this, slot, ticket, fraction] { emit progress(slot, ticket, fraction); },
        Qt::QueuedConnection);
  };
  const std::shared_ptr<render::CancelToken> token = job.cancel;
  try {
    auto on_pass = [&](const ViewImage& pass) {
      auto shared = std::make_shared<const ViewImage>(pass);
      QMetaObject::invokeMethod(
          this,
          [this, slot, ticket, shared, token] {
            if (!token->cancelled()) emit imageReady(slot, ticket, shared, Stage::refining);
          },
          Qt::QueuedConnection);
    };
    ViewImage image = job.stage == Stage::final
                          ? render_view(*source, scenes_, job.view, control, on_pass)
                          : render_view(*source, scenes_, job.view, control);
    auto shared = std::make_shared<const ViewImage>(std::move(image));
    const Stage stage = job.stage;
    QMetaObject::invokeMethod(
        this,
        [this, slot, ticket, shared, token, stage, source] {
          // A job cancelled after it finished (the study was replaced, the view moved on) is
          // not delivered, nor cached for a source that is no longer open.
          if (token->cancelled() || source != source_) {
            emit jobCancelled(slot, ticket);
            return;
          }
          if (stage == Stage::final) cache_.insert(shared->view.key(), shared, shared->bytes());
          emit imageReady(slot, ticket, shared, stage);
        },
        Qt::QueuedConnection);
  } catch (const render::Cancelled&) {
    QMetaObject::invokeMethod(
        this, [this, slot, ticket] { emit jobCancelled(slot, ticket); }, Qt::QueuedConnection);
  } catch (const std::exception& e) {
    const QString message = QString::fromStdString(e.what());
    QMetaObject::invokeMethod(
        this,
        [this, slot, ticket, message, token] {
          if (token->cancelled())
            emit jobCancelled(slot, ticket);
          else
            emit renderFailed(slot, ticket, message);
        },
        Qt::QueuedConnection);
  }
}

}  // namespace echo4d::workstation
