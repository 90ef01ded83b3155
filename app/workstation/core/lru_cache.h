// A least-recently-used cache bounded in bytes: the window's final images (keyed by phase,
// method spec, camera, mapping and size) and the mapped volumes the methods render from. Values
// are shared, so an entry evicted while a panel still shows it stays alive until the panel lets
// go. Not thread-safe: the window uses it from the GUI thread only (the render worker has its
// own lock around the scene cache).
#pragma once

#include <cstddef>
#include <list>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>

namespace echo4d::workstation {

template <class Value>
class LruCache {
 public:
  explicit LruCache(std::size_t capacity_bytes) : capacity_(capacity_bytes) {}

  // The value under `key` (now the most recently used), or nullptr.
  std::shared_ptr<const Value> find(const std::string& key) {
    auto it = index_.find(key);
    if (it == index_.end()) return nullptr;
    order_.splice(order_.begin(), order_, it->second);
    return it->second->value;
  }
  bool contains(const std::string& key) const { return index_.count(key) != 0; }

  // Inserts or replaces, then evicts least recently used entries until the total fits. An entry
  // larger than the capacity is not kept at all.
  void insert(const std::string& key, std::shared_ptr<const Value> value, std::size_t bytes) {
    erase(key);
    if (bytes > capacity_) return;
    order_.push_front(Entry{key, std::move(value), bytes});
    index_[key] = order_.begin();
    bytes_ += bytes;
    trim();
  }
  void erase(const std::string& key) {
    auto it = index_.find(key);
    if (it == index_.end()) return;
    bytes_ -= it->second->bytes;
    order_.erase(it->second);
    index_.erase(it);
  }
  void clear() {
    order_.clear();
    index_.clear();
    bytes_ = 0;
  }
  void set_capacity(std::size_t capacity_bytes) {
    capacity_ = capacity_bytes;
    trim();
  }

  std::size_t bytes() const { return bytes_; }
  std::size_t capacity() const { return capacity_; }
  std::size_t size() const { return index_.size(); }

 private:
  struct Entry {
    std::string key;
    std::shared_ptr<const Value> value;
    std::size_t bytes;
  };
  void trim() {
    while (bytes_ > capacity_ && !order_.empty()) {
      bytes_ -= order_.back().bytes;
      index_.erase(order_.back().key);
      order_.pop_back();
    }
  }
  std::size_t capacity_;
  std::size_t bytes_ = 0;
  std::list<Entry> order_;  // most recently used first
  std::unordered_map<std::string, typename std::list<Entry>::iterator> index_;
};

}  // namespace echo4d::workstation
