// Bounded outbound queue (outbound_queue.hpp). Three FIFO lists, one per priority, each in push
// order; a global sequence number says which list front is the oldest overall, so eviction (always
// at the front of the bulk or normal list) and delivery are both O(1) and survivors keep their
// push order.
#include "llmaterial/daemon/outbound_queue.hpp"

#include <cassert>
#include <limits>
#include <utility>

namespace llmaterial::daemon {
namespace {

constexpr std::size_t index_of(msg_priority p) { return static_cast<std::size_t>(p); }
static_assert(index_of(msg_priority::bulk) == 0 && index_of(msg_priority::normal) == 1 &&
              index_of(msg_priority::must_deliver) == 2);

std::size_t saturating_mul(std::size_t a, std::size_t b) {
  return b != 0 && a > std::numeric_limits<std::size_t>::max() / b ? std::numeric_limits<std::size_t>::max() : a * b;
}

}  // namespace

outbound_queue::outbound_queue(outbound_limits limits) : limits_(limits) {}

std::size_t outbound_queue::oldest_list() const noexcept {
  std::size_t oldest = none;
  for (std::size_t i = 0; i < lists_.size(); ++i) {
    if (!lists_[i].empty() && (oldest == none || lists_[i].front().seq < lists_[oldest].front().seq)) oldest = i;
  }
  return oldest;
}

bool outbound_queue::over_limits() const noexcept {
  return bytes_ > limits_.max_bytes || size() > limits_.max_messages;
}

void outbound_queue::drop_front(std::deque<entry>& list) {
  const std::size_t n = list.front().text.size();
  bytes_ -= n;
  ++dropped_total_;
  dropped_bytes_total_ += n;
  list.pop_front();
}

std::size_t outbound_queue::push(std::string text, msg_priority p) {
  // Refused: a dead queue must not grow while the daemon closes the client, and a droppable
  // message over the whole budget could only be kept by evicting everything, uselessly.
  if (overflowed_ || (p != msg_priority::must_deliver && text.size() > limits_.max_bytes)) {
    ++dropped_total_;
    dropped_bytes_total_ += text.size();
    return 1;
  }
  bytes_ += text.size();
  if (p == msg_priority::must_deliver) must_bytes_ += text.size();
  lists_[index_of(p)].push_back({next_seq_++, std::move(text)});

  auto& bulk = lists_[index_of(msg_priority::bulk)];
  auto& normal = lists_[index_of(msg_priority::normal)];
  std::size_t dropped = 0;
  while (over_limits()) {
    std::deque<entry>* victim = !bulk.empty() ? &bulk : !normal.empty() ? &normal : nullptr;
    if (victim == nullptr) break;  // only must_deliver left: over budget is tolerated up to the hard cap
    drop_front(*victim);
    ++dropped;
  }
  const std::size_t must_count = lists_[index_of(msg_priority::must_deliver)].size();
  if (must_bytes_ > saturating_mul(limits_.max_bytes, limits_.hard_cap_factor) ||
      must_count > saturating_mul(limits_.max_messages, limits_.hard_cap_factor)) {
    overflowed_ = true;
  }
  return dropped;
}

const std::string& outbound_queue::front() const {
  static const std::string empty_text;
  const std::size_t i = oldest_list();
  assert(i != none && "outbound_queue::front on an empty queue");
  return i != none ? lists_[i].front().text : empty_text;
}

void outbound_queue::pop() { (void)take(); }

std::string outbound_queue::take() {
  const std::size_t i = oldest_list();
  assert(i != none && "outbound_queue::take/pop on an empty queue");
  if (i == none) return {};
  std::string text = std::move(lists_[i].front().text);
  bytes_ -= text.size();
  if (i == index_of(msg_priority::must_deliver)) must_bytes_ -= text.size();
  lists_[i].pop_front();
  return text;
}

}  // namespace llmaterial::daemon
