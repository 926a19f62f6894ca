#pragma once
/// The analysis of frames, made once and run many times: the same code serves a capture file, an
/// upload and frames arriving live, so all three give the same numbers. pipeline::analyze is a
/// frame_analyzer run over the capture's frames.
#include <cstddef>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "llmaterial/dsp/frame_processor.hpp"
#include "llmaterial/pipeline/analyze.hpp"
#include "llmaterial/pipeline/capture_source.hpp"
#include "llmaterial/pipeline/error.hpp"

namespace llmaterial::pipeline {

/// The empty-scene background model from header-less frames (a live "record empty scene"), each
/// cfg.derived.bytes_per_frame bytes: the layout from options.layout and the cfg (no self-check),
/// the range window from options.processing. Bit-identical to the model analyze builds from a
/// background capture made of these frames. Errors: invalid_argument (no frames),
/// invalid_capture (a frame of the wrong size, a layout the config cannot be decoded in).
result<dsp::background_model> build_background(const dsp::radar_config& cfg,
                                               std::span<const std::span<const std::byte>> frames,
                                               const measure_options& options);

/// Analyses captures of one radar config with one set of options. create() checks the
/// calibration, builds the background model (from options.background, streamed) and measures the
/// reference capture once, and plans FFTW once; each analyze() then streams its frames through
/// the fused decode + window + background chain in buffers sized once. One per worker or live
/// source: movable, not copyable, not thread-safe.
class frame_analyzer {
 public:
  /// The layout of live frames is resolved from options.measure.layout and the cfg (auto-detect
  /// is ignored here; the background and reference captures get it as analyze gives it). The
  /// pointers in `options` are only read during create(). Errors: mismatch (calibration or
  /// background that does not fit), invalid_capture/io (background or reference capture),
  /// invalid_config/invalid_argument (processing options), and the reference's no_target.
  static result<frame_analyzer> create(const dsp::radar_config& cfg, const analyze_options& options);
  frame_analyzer(frame_analyzer&&) noexcept;
  frame_analyzer& operator=(frame_analyzer&&) noexcept;
  ~frame_analyzer();

  /// N ≥ 1 header-less frames (each cfg.derived.bytes_per_frame bytes, borrowed for the call) →
  /// the same `analysis` analyze() gives for a capture made of exactly these frames, named
  /// `name`; maps of the last frame if options.maps. Errors: invalid_argument (no frames),
  /// invalid_capture (a frame of the wrong size), no_target.
  result<analysis> analyze(std::span<const std::span<const std::byte>> frames, const std::string& name);
  /// The same over an opened capture (open_capture), in its own detected or requested layout;
  /// `capture` gives the name and files for the summary.
  result<analysis> analyze(capture_source& source, const capture_data& capture);

  /// Replaces the background model (a live "record empty scene"). Errors: mismatch when its
  /// dimensions or range window differ from the config and processing.
  result<void> set_background(dsp::background_model model);
  /// Whether the next analyses return the maps (a live source sends them a few times a second,
  /// not with every frame).
  void set_maps(bool maps);
  /// The layout analyze(frames) decodes live frames in.
  const dsp::capture_layout& layout() const;
  /// What create() spent on the background and reference captures.
  const stage_timings& setup_timings() const;

 private:
  struct state;
  explicit frame_analyzer(std::unique_ptr<state> s);
  std::unique_ptr<state> s_;
};

}  // namespace llmaterial::pipeline
