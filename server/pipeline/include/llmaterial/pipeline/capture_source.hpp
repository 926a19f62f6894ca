#pragma once
/// A capture opened for reading frame by frame: the one way analyze, calibrate and the background
/// and reference captures get at their frames, from memory (uploads) or from files (the CLI).
#include <memory>
#include <optional>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/frame_source.hpp"
#include "llmaterial/pipeline/analyze.hpp"
#include "llmaterial/pipeline/error.hpp"

namespace llmaterial::pipeline {

/// An opened capture: its frames and what its stream holds. Movable; borrows the capture_data's
/// bytes (they must outlive it) except for framed records, whose unframed stream it owns.
struct capture_source {
  std::unique_ptr<dsp::frame_source> frames;
  /// layout, bytes_in, frames, dropped bytes/chirps, framing and their warnings, as decode_capture
  /// reports them; clipped_samples and total_components are filled by whoever processes the frames.
  dsp::decode_report report;
  std::optional<dsp::layout_detection> detection;  ///< when the layout request asked for auto
  std::optional<dsp::capture_stream> stream;       ///< in-memory stream (uploads, framed records)
};

/// The layout `request` asks for without self-check: the cfg's default_layout with the request's
/// fields over it.
dsp::capture_layout resolve_layout(const dsp::radar_config& cfg, const layout_request& request);

/// Opens a capture: files are read a frame at a time (pread into one buffer); bytes in memory are
/// sliced. Framed records (formats.md §2.1) are unframed into memory first, bounded to twice the
/// payload they carry. `--layout auto` runs the self-check on the first ≤ 4 frames only.
/// Errors: invalid_capture (empty, shorter than one frame, corrupt framing, a layout the config
/// cannot be decoded in), io (a file that cannot be opened), invalid_argument.
result<capture_source> open_capture(const capture_data& capture, const dsp::radar_config& cfg,
                                    const layout_request& layout);

}  // namespace llmaterial::pipeline
