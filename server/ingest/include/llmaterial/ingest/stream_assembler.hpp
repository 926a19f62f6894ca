#pragma once
/// DCA1000 data datagrams → whole frames, by stream offset (formats.md §1.2, docs/live.md
/// "Counters"). Raw mode has no frame markers: byte 0 of the stream (the first payload byte after
/// RECORD_START) is the first sample of frame 0, so frame f is the bytes [f·F, (f+1)·F) for a
/// frame of F bytes. Each payload is placed at its `byte_count`; a range no datagram covered is
/// zero-filled and counted lost. Datagrams may arrive reordered or twice.
///
/// Memory is fixed at construction: `frames_in_flight` frame buffers and a sequence-number bitmap.
/// A datagram whose frame lies beyond that window pushes the oldest open frames out (with their
/// gaps); one far behind it is counted `late` and dropped. Nothing here grows with the stream.
/// Not thread-safe: one assembler per receiving thread.
#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>
#include <vector>

namespace llmaterial::ingest {

/// The counters of docs/api.md `source_status` that the stream defines (the receiver adds
/// `foreign` and `kernel_drops`; the source adds `fps` and `dsp_ms_p50`).
struct stream_counters {
  std::uint64_t packets = 0;           ///< distinct valid data datagrams
  std::uint64_t bytes = 0;             ///< their payload bytes
  std::uint64_t lost_packets = 0;      ///< sequence numbers missing below the highest received (+ the tail at the end)
  std::uint64_t lost_bytes = 0;        ///< stream bytes missing below the highest received (+ the tail at the end)
  std::uint64_t out_of_order = 0;      ///< valid, new datagrams that arrived after a higher sequence number
  std::uint64_t duplicates = 0;        ///< repeats of a sequence number already received
  std::uint64_t frames = 0;            ///< frames complete by stream offset (the stream went past their end)
  std::uint64_t frames_with_loss = 0;  ///< frames touched by a lost byte range
  std::uint64_t invalid = 0;           ///< datagrams from the DCA1000 failing the checks (short, > 1456 B, inconsistent byte count)
  std::uint64_t late = 0;              ///< valid datagrams for a frame already handed on, or far behind the window
  std::uint64_t restarts = 0;          ///< the sequence started again at 1 (DCA1000 restarted, new RECORD_START)
  std::uint64_t foreign = 0;           ///< datagrams from another address (set by the receiver)
  std::uint64_t kernel_drops = 0;      ///< datagrams the kernel dropped on the socket, SO_RXQ_OVFL (set by the receiver)
};

/// A whole frame as it leaves the assembler: valid only during the sink call.
struct frame_view {
  std::uint64_t number = 0;           ///< 0-based from the stream offset; continues across restarts
  std::span<const std::byte> bytes;   ///< exactly frame_bytes, gaps zero-filled
  std::uint64_t lost_bytes = 0;       ///< bytes of this frame no datagram covered
};
using frame_sink = std::function<void(const frame_view&)>;

struct assembler_options {
  std::size_t frame_bytes = 0;        ///< radar_config::derived.bytes_per_frame
  std::size_t frames_in_flight = 4;   ///< open frame buffers (memory = this × frame_bytes)
  /// A frame with a gap is handed on once the stream is this many full datagrams past its end
  /// (a complete frame goes at once): how far a datagram may be reordered and still count.
  std::size_t reorder_packets = 64;
};

class stream_assembler {
 public:
  /// frame_bytes must be > 0 (a zero is treated as one byte, so nothing divides by zero).
  explicit stream_assembler(const assembler_options& options);

  /// One datagram's UDP payload (header + payload). Frames completed by it go to `sink`, in
  /// frame order; frames nothing arrived for are counted but not handed on.
  void push(std::span<const std::byte> datagram, const frame_sink& sink);
  /// The stream ended (RECORD_STOP and its grace period for the short final packet passed): open
  /// frames go to `sink` with their gaps; the missing tail of the last frame counts as lost.
  /// The next datagram starts a new stream; frame numbers continue.
  void finish(const frame_sink& sink);

  /// Whether some frame is still waiting for datagrams (one was partly received).
  bool has_open_frames() const;

  const stream_counters& counters() const { return c_; }
  stream_counters& counters() { return c_; }
  std::size_t frame_bytes() const { return frame_bytes_; }

 private:
  struct slot {
    std::uint64_t frame = 0;  // stream frame index
    bool open = false;
    std::uint64_t covered = 0;
    std::vector<std::byte> bytes;
  };
  void begin_stream(std::uint32_t seq, std::uint64_t offset);
  void place(std::uint64_t offset, std::span<const std::byte> payload, const frame_sink& sink);
  void emit_ready(const frame_sink& sink);
  void emit_front(const frame_sink& sink);
  slot& slot_for(std::uint64_t frame);
  bool seen(std::uint32_t seq) const;
  void mark(std::uint32_t seq);
  void advance_max_seq(std::uint32_t seq);
  void update_lost();

  std::size_t frame_bytes_;
  std::size_t reorder_packets_;
  std::vector<slot> slots_;
  std::vector<std::uint64_t> seen_;  // bitmap over the last window_ sequence numbers
  static constexpr std::uint32_t window_ = 1u << 16;

  stream_counters c_;
  bool started_ = false;
  std::uint32_t first_seq_ = 1, max_seq_ = 0;
  std::uint64_t first_offset_ = 0, max_end_ = 0;
  std::uint64_t next_frame_ = 0;       // lowest stream frame not yet handed on or skipped
  std::uint64_t number_base_ = 0;      // frame numbers of earlier streams
  std::uint64_t stream_packets_ = 0, stream_bytes_ = 0;
  std::uint64_t lost_packets_done_ = 0, lost_bytes_done_ = 0;
};

}  // namespace llmaterial::ingest
