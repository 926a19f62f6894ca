#include "llmaterial/dsp/frame_source.hpp"

#include <string>

namespace llmaterial::dsp {

namespace {

error index_error(std::size_t index, std::size_t frames) {
  return {error_kind::invalid_argument,
          "frame " + std::to_string(index) + " requested from a stream of " + std::to_string(frames) + " frames"};
}

}  // namespace

span_frame_source::span_frame_source(std::span<const std::byte> stream, std::size_t bytes_per_frame) noexcept
    : stream_(stream), bytes_per_frame_(bytes_per_frame), frames_(bytes_per_frame ? stream.size() / bytes_per_frame : 0) {}

result<std::span<const std::byte>> span_frame_source::frame(std::size_t index) {
  if (index >= frames_) return tl::unexpected(index_error(index, frames_));
  return stream_.subspan(index * bytes_per_frame_, bytes_per_frame_);
}

result<std::span<const std::byte>> frame_list_source::frame(std::size_t index) {
  if (index >= frames_.size()) return tl::unexpected(index_error(index, frames_.size()));
  const auto f = frames_[index];
  if (f.size() != bytes_per_frame_) {
    return fail(error_kind::invalid_capture, "frame " + std::to_string(index) + " has " + std::to_string(f.size()) +
                                                 " bytes; one frame of this config is " +
                                                 std::to_string(bytes_per_frame_) + " bytes");
  }
  return f;
}

result<capture_stream> capture_stream::open(std::span<const std::byte> bytes, decode_report& report) {
  capture_stream s;
  s.borrowed_ = bytes;
  if (looks_framed(bytes)) {
    auto unframed = unframe_records(bytes);
    if (!unframed) return tl::unexpected(unframed.error());
    report_framing(*unframed, report);
    s.unframed_ = std::move(unframed->bytes);
    s.framed_ = true;
  }
  return s;
}

}  // namespace llmaterial::dsp
