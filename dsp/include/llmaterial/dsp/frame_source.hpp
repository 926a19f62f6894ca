#pragma once
/// Frame-by-frame access to a header-less capture stream, so that a capture of any length is
/// processed in constant memory: the processing reads one frame's bytes at a time and decodes
/// them fused with the windowing (frame_processor::process_capture), never into a whole cube.
/// dsp only holds bytes in memory; sources backed by files live with the callers that read files
/// (server/pipeline's file_frame_source).
#include <cstddef>
#include <span>
#include <vector>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/error.hpp"
#include "llmaterial/dsp/radar_config.hpp"

namespace llmaterial::dsp {

/// Random access to the complete frames of a header-less stream. frame(i) gives frame i's
/// bytes_per_frame() bytes; the span stays valid until the next frame() call on the same source
/// (a file-backed source reads into one reused buffer). Not thread-safe; one per user.
class frame_source {
 public:
  virtual ~frame_source() = default;
  /// Number of complete frames.
  virtual std::size_t frames() const noexcept = 0;
  virtual std::size_t bytes_per_frame() const noexcept = 0;
  /// Frame `index`. Errors: invalid_argument for index >= frames() or a frame of the wrong size;
  /// whatever the backing store reports (a failed read names the file and offset).
  virtual result<std::span<const std::byte>> frame(std::size_t index) = 0;
};

/// The frames of a stream in memory, as slices of `stream` (borrowed: it must outlive the
/// source). Bytes after the last complete frame are ignored.
class span_frame_source final : public frame_source {
 public:
  span_frame_source(std::span<const std::byte> stream, std::size_t bytes_per_frame) noexcept;
  std::size_t frames() const noexcept override { return frames_; }
  std::size_t bytes_per_frame() const noexcept override { return bytes_per_frame_; }
  result<std::span<const std::byte>> frame(std::size_t index) override;

 private:
  std::span<const std::byte> stream_;
  std::size_t bytes_per_frame_ = 0;
  std::size_t frames_ = 0;
};

/// Frames handed in one by one (the live path): each span is one frame (borrowed). A span of
/// another size than bytes_per_frame is reported by frame() as invalid_capture.
class frame_list_source final : public frame_source {
 public:
  frame_list_source(std::span<const std::span<const std::byte>> frames, std::size_t bytes_per_frame) noexcept
      : frames_(frames), bytes_per_frame_(bytes_per_frame) {}
  std::size_t frames() const noexcept override { return frames_.size(); }
  std::size_t bytes_per_frame() const noexcept override { return bytes_per_frame_; }
  result<std::span<const std::byte>> frame(std::size_t index) override;

 private:
  std::span<const std::span<const std::byte>> frames_;
  std::size_t bytes_per_frame_ = 0;
};

/// A capture's header-less stream in memory: the caller's bytes as they are, or, when they are
/// per-packet framed records (looks_framed), the unframed copy this object owns.
class capture_stream {
 public:
  /// Removes framing when `bytes` looks framed (filling report's framed_records, packets,
  /// lost_bytes and the zero-fill warning as decode_capture does). `bytes` is borrowed unless
  /// framed. Errors: as unframe_records.
  static result<capture_stream> open(std::span<const std::byte> bytes, decode_report& report);
  std::span<const std::byte> bytes() const noexcept { return framed_ ? std::span<const std::byte>(unframed_) : borrowed_; }
  bool framed() const noexcept { return framed_; }

 private:
  std::span<const std::byte> borrowed_;
  std::vector<std::byte> unframed_;
  bool framed_ = false;
};

/// What a header-less stream of `stream_bytes` bytes holds in `layout`, exactly as decode_capture
/// reports it: sets report.layout, bytes_in, frames, dropped_bytes, dropped_chirps,
/// truncated_chirp and the partial-frame warning (clipped_samples and total_components are left
/// to whoever processes the frames). Returns the number of complete frames. Errors:
/// invalid_capture when the stream is empty or shorter than one frame; as validate_layout.
result<std::size_t> describe_stream(std::size_t stream_bytes, const radar_config& cfg, const capture_layout& layout,
                                    decode_report& report);

/// Adds the framed-records fields and warning of `unframed` to `report` (what capture_stream::open
/// and decode_capture report for a framed capture).
void report_framing(const unframed_stream& unframed, decode_report& report);

}  // namespace llmaterial::dsp
