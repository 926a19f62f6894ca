#pragma once
/// One WebSocket client's bounded queue of outbound text messages (JSON). A slow client must
/// neither grow memory without bound nor delay the others, so push() evicts when the queue would
/// exceed its byte budget or message cap: the oldest `bulk` message first (heatmaps: the next
/// frame supersedes it), else the oldest `normal` one; `must_deliver` messages are never evicted.
/// The message just pushed takes part, so a heatmap pushed into a queue full of tokens is itself
/// the one dropped. When must_deliver messages alone pass the hard cap (hard_cap_factor × either
/// limit) the queue is overflowed(): the client is hopelessly behind and the daemon closes it.
/// Delivery order is push order of the surviving messages. push, pop and take are O(1) amortised.
/// Not thread-safe: one owner, the client session's strand.
#include <array>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <string>

namespace llmaterial::daemon {

/// How expendable a message is when its client falls behind.
enum class msg_priority {
  bulk,         ///< superseded by the next one of its kind (maps heatmaps); dropped first
  normal,       ///< parameters, llm_token, kb_progress, source_status, non-final job, pong …; dropped next
  must_deliver  ///< result, final job state; never dropped (see overflowed())
};

/// A client queue's limits. Bytes are message text bytes (std::string::size()).
struct outbound_limits {
  std::size_t max_bytes = 4 << 20;   ///< byte budget droppable messages are evicted to keep
  std::size_t max_messages = 1024;   ///< message cap, likewise
  std::size_t hard_cap_factor = 4;   ///< overflowed() once must_deliver alone pass factor × a limit
};

/// The bounded outbound queue of one client. Not thread-safe (the session's strand owns it).
class outbound_queue {
 public:
  /// An empty queue with `limits`.
  explicit outbound_queue(outbound_limits limits = {});

  /// Appends `text`, then evicts the oldest bulk, else oldest normal messages while over a limit.
  /// A bulk or normal message larger than max_bytes is refused outright (evicting others could
  /// not make it fit); a must_deliver one is kept however large. After overflowed() every push is
  /// refused. Returns the number of messages this call dropped: evicted older ones, plus the new
  /// one when it was refused or evicted (0 normally). May invalidate references from front().
  std::size_t push(std::string text, msg_priority p);

  /// No queued messages.
  bool empty() const noexcept { return size() == 0; }
  /// Queued messages.
  std::size_t size() const noexcept { return lists_[0].size() + lists_[1].size() + lists_[2].size(); }
  /// Text bytes queued.
  std::size_t bytes() const noexcept { return bytes_; }

  /// The oldest queued message. Empty queue: a bug, assert; release builds return "". The
  /// reference lasts until the next push() or pop(): for an async write use take() instead.
  const std::string& front() const;
  /// Removes the oldest message. Empty queue: a bug, assert; a no-op in release builds.
  void pop();
  /// Removes the oldest message and returns it — the way to hold the text across an async write,
  /// since push() may evict any queued message. Empty queue: a bug, assert; "" in release builds.
  std::string take();

  /// Messages dropped since construction (evicted or refused), for metrics.
  std::size_t dropped_total() const noexcept { return dropped_total_; }
  /// Text bytes of those messages.
  std::size_t dropped_bytes_total() const noexcept { return dropped_bytes_total_; }
  /// Sticky: must_deliver messages alone once exceeded hard_cap_factor × max_bytes or
  /// × max_messages. The daemon should close the client.
  bool overflowed() const noexcept { return overflowed_; }

 private:
  struct entry {
    std::uint64_t seq;  // global push order, to merge the three lists
    std::string text;
  };
  static constexpr std::size_t none = 3;
  std::size_t oldest_list() const noexcept;  // index into lists_, or none when empty
  bool over_limits() const noexcept;
  void drop_front(std::deque<entry>& list);

  outbound_limits limits_;
  std::array<std::deque<entry>, 3> lists_;  // indexed by msg_priority, each in push order
  std::uint64_t next_seq_ = 0;
  std::size_t bytes_ = 0;
  std::size_t must_bytes_ = 0;
  std::size_t dropped_total_ = 0;
  std::size_t dropped_bytes_total_ = 0;
  bool overflowed_ = false;
};

}  // namespace llmaterial::daemon
