#include "llmaterial/ingest/stream_assembler.hpp"

#include <algorithm>
#include <cstring>

#include "llmaterial/ingest/dca1000.hpp"

namespace llmaterial::ingest {

namespace {
constexpr std::uint64_t payload = dca1000::max_payload_bytes;
}

stream_assembler::stream_assembler(const assembler_options& o)
    : frame_bytes_(std::max<std::size_t>(1, o.frame_bytes)),
      reorder_packets_(o.reorder_packets),
      slots_(std::max<std::size_t>(1, o.frames_in_flight)),
      seen_(window_ / 64, 0) {
  for (auto& s : slots_) s.bytes.resize(frame_bytes_);
}

void stream_assembler::begin_stream(std::uint32_t seq, std::uint64_t offset) {
  // A stream seen from (near) its first datagram starts at sequence 1, offset 0, whatever arrived
  // first; one joined later (the DCA1000 was already recording) starts at its first datagram, and
  // its first frame is the first whole one after it.
  if (seq <= reorder_packets_ + 1) {
    first_seq_ = 1;
    first_offset_ = 0;
  } else {
    first_seq_ = seq;
    first_offset_ = offset;
  }
  max_seq_ = first_seq_ - 1;
  max_end_ = first_offset_;
  next_frame_ = (first_offset_ + frame_bytes_ - 1) / frame_bytes_;
  stream_packets_ = stream_bytes_ = 0;
  std::fill(seen_.begin(), seen_.end(), 0);
  for (auto& s : slots_) s.open = false;
  started_ = true;
}

bool stream_assembler::seen(std::uint32_t seq) const {
  if (seq > max_seq_) return false;
  return (seen_[(seq % window_) / 64] >> (seq % 64)) & 1u;
}

void stream_assembler::mark(std::uint32_t seq) { seen_[(seq % window_) / 64] |= std::uint64_t{1} << (seq % 64); }

void stream_assembler::advance_max_seq(std::uint32_t seq) {
  if (seq - max_seq_ >= window_) {
    std::fill(seen_.begin(), seen_.end(), 0);
  } else {
    for (std::uint32_t s = max_seq_ + 1; s <= seq; ++s) seen_[(s % window_) / 64] &= ~(std::uint64_t{1} << (s % 64));
  }
  max_seq_ = seq;
}

void stream_assembler::update_lost() {
  const std::uint64_t expected = max_seq_ >= first_seq_ ? std::uint64_t{max_seq_} - first_seq_ + 1 : 0;
  c_.lost_packets = lost_packets_done_ + (expected > stream_packets_ ? expected - stream_packets_ : 0);
  const std::uint64_t span = max_end_ - first_offset_;
  c_.lost_bytes = lost_bytes_done_ + (span > stream_bytes_ ? span - stream_bytes_ : 0);
}

stream_assembler::slot& stream_assembler::slot_for(std::uint64_t frame) {
  slot& s = slots_[frame % slots_.size()];
  if (!s.open || s.frame != frame) {
    s.open = true;
    s.frame = frame;
    s.covered = 0;
    std::memset(s.bytes.data(), 0, s.bytes.size());
  }
  return s;
}

void stream_assembler::emit_front(const frame_sink& sink) {
  slot& s = slots_[next_frame_ % slots_.size()];
  ++c_.frames;
  if (s.open && s.frame == next_frame_) {
    const std::uint64_t lost = frame_bytes_ - s.covered;
    if (lost) ++c_.frames_with_loss;
    if (sink) sink(frame_view{number_base_ + next_frame_, s.bytes, lost});
    s.open = false;
  } else {
    ++c_.frames_with_loss;  // the stream went past a frame no datagram reached
  }
  ++next_frame_;
}

void stream_assembler::emit_ready(const frame_sink& sink) {
  const std::uint64_t slack = reorder_packets_ * payload;
  for (;;) {
    const std::uint64_t end = (next_frame_ + 1) * frame_bytes_;
    const slot& s = slots_[next_frame_ % slots_.size()];
    const bool complete = s.open && s.frame == next_frame_ && s.covered == frame_bytes_;
    if (!complete && max_end_ < end + slack) break;
    emit_front(sink);
  }
}

void stream_assembler::place(std::uint64_t offset, std::span<const std::byte> data, const frame_sink& sink) {
  bool late = false;
  std::size_t i = 0;
  while (i < data.size()) {
    const std::uint64_t pos = offset + i;
    const std::uint64_t f = pos / frame_bytes_;
    const std::size_t within = static_cast<std::size_t>(pos % frame_bytes_);
    const std::size_t take = std::min(data.size() - i, frame_bytes_ - within);
    if (f < next_frame_) {
      late = true;
    } else {
      const std::uint64_t k = slots_.size();
      // Room for frame f: hand the oldest open frames on; frames between them and f that no
      // datagram reached are counted at once, never iterated (a jump costs O(k), not O(jump)).
      while (f >= next_frame_ + k) {
        bool any_open = false;
        for (const auto& s : slots_) any_open = any_open || s.open;
        if (!any_open) {
          const std::uint64_t skip = f - k + 1 - next_frame_;
          c_.frames += skip;
          c_.frames_with_loss += skip;
          next_frame_ += skip;
          break;
        }
        emit_front(sink);
      }
      slot& s = slot_for(f);
      std::memcpy(s.bytes.data() + within, data.data() + i, take);
      s.covered += take;
    }
    i += take;
  }
  if (late) ++c_.late;
}

void stream_assembler::push(std::span<const std::byte> datagram, const frame_sink& sink) {
  const auto h = dca1000::decode_data_header(datagram);
  const auto data = datagram.size() >= dca1000::data_header_bytes ? datagram.subspan(dca1000::data_header_bytes)
                                                                  : std::span<const std::byte>{};
  if (!h || h->seq == 0 || data.size() > payload || h->byte_count != std::uint64_t{h->seq - 1} * payload) {
    ++c_.invalid;
    return;
  }
  if (!started_) {
    begin_stream(h->seq, h->byte_count);
  } else if (h->seq < max_seq_ && (max_seq_ - h->seq >= window_ / 2 ||
                                    (h->seq <= reorder_packets_ + 1 && max_seq_ > 4 * (reorder_packets_ + 1) && seen(h->seq)))) {
    // Far behind everything received, or a repeat of one of the stream's first datagrams long
    // after them: the DCA1000 started counting again (power cycle, a new RECORD_START from
    // another tool) — or, far behind but not near the start, a straggler from long ago.
    if (h->seq <= reorder_packets_ + 1) {
      finish(sink);
      ++c_.restarts;
      begin_stream(h->seq, h->byte_count);
    } else {
      ++c_.late;
      return;
    }
  }
  if (h->seq < first_seq_) {
    ++c_.late;
    return;
  }
  if (seen(h->seq)) {
    ++c_.duplicates;
    return;
  }
  if (h->seq < max_seq_) ++c_.out_of_order;
  else advance_max_seq(h->seq);
  mark(h->seq);
  ++c_.packets;
  ++stream_packets_;
  c_.bytes += data.size();
  stream_bytes_ += data.size();
  max_end_ = std::max(max_end_, h->byte_count + data.size());
  place(h->byte_count, data, sink);
  update_lost();
  emit_ready(sink);
}

bool stream_assembler::has_open_frames() const {
  return std::any_of(slots_.begin(), slots_.end(), [](const slot& s) { return s.open; });
}

void stream_assembler::finish(const frame_sink& sink) {
  if (!started_) return;
  while (next_frame_ * frame_bytes_ < max_end_) {
    const std::uint64_t end = (next_frame_ + 1) * frame_bytes_;
    if (end > max_end_) {
      // The last frame's missing tail: the short final packet never came.
      const std::uint64_t tail = end - max_end_;
      lost_bytes_done_ += tail;
      lost_packets_done_ += (tail + payload - 1) / payload;
    }
    emit_front(sink);
  }
  update_lost();
  lost_packets_done_ = c_.lost_packets;
  lost_bytes_done_ = c_.lost_bytes;
  number_base_ += next_frame_;
  started_ = false;
}

}  // namespace llmaterial::ingest
