#pragma once
// ReorderBuffer: a jitter buffer's reordering half, shared by the desktop decoder's playout and
// the browser viewer. Items (opened datagrams) go in by extended RTP sequence number with
// their arrival time and come out in sequence order: the next expected at once; after a gap,
// the later ones wait up to the playout delay for the missing one, then go on without it.
// No clock of its own: the caller passes the time (microseconds, any monotonic origin).
#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <utility>

namespace mbasic::protocol {

template <class T>
class ReorderBuffer {
 public:
  // About two seconds of datagrams at 30 a second: with that many held, the first goes on
  // whatever the delay.
  static constexpr std::size_t kDefaultCapacity = 64;

  explicit ReorderBuffer(std::int64_t delay_us = 0, std::size_t capacity = kDefaultCapacity)
      : delay_us_(delay_us), capacity_(capacity) {}

  // A new stream: nothing held; the first item pushed (or start_at) sets the expected number.
  void reset(std::int64_t delay_us) {
    waiting_.clear();
    next_.reset();
    delay_us_ = delay_us;
  }
  // The next expected item (a stream whose earlier items were handled elsewhere).
  void start_at(std::uint64_t next) { next_ = next; }

  // False, the item not taken: its turn passed (the items after it came out without it).
  bool push(std::uint64_t ext, T item, std::int64_t arrival_us) {
    if (!next_) next_ = ext;
    if (ext < *next_) return false;
    waiting_.insert_or_assign(ext, Entry{std::move(item), arrival_us});
    return true;
  }

  struct Released {
    T item;
    std::int64_t arrival_us = 0;
    bool after_gap = false;  // items before it were given up
  };
  // The next item whose turn came at now_us (all: every item held, gaps or not), or none.
  std::optional<Released> pop(std::int64_t now_us, bool all = false) {
    if (waiting_.empty()) return std::nullopt;
    auto it = waiting_.begin();
    const bool in_order = it->first == *next_;
    if (!in_order && !all && now_us - it->second.arrival_us < delay_us_ && waiting_.size() < capacity_)
      return std::nullopt;
    Released r{std::move(it->second.item), it->second.arrival_us, !in_order};
    next_ = it->first + 1;
    waiting_.erase(it);
    return r;
  }

  std::size_t size() const noexcept { return waiting_.size(); }
  bool empty() const noexcept { return waiting_.empty(); }
  std::int64_t delay_us() const noexcept { return delay_us_; }

 private:
  struct Entry {
    T item;
    std::int64_t arrival_us = 0;
  };
  std::map<std::uint64_t, Entry> waiting_;
  std::optional<std::uint64_t> next_;
  std::int64_t delay_us_;
  std::size_t capacity_;
};

}  // namespace mbasic::protocol
