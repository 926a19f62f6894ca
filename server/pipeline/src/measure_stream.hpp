#pragma once
// Private to llmaterial_pipeline: the steps analyze, calibrate and frame_analyzer share, so that
// all of them process frames alike.
#include <chrono>
#include <optional>
#include <string>

#include "llmaterial/dsp/em_estimation.hpp"
#include "llmaterial/dsp/frame_processor.hpp"
#include "llmaterial/dsp/target.hpp"
#include "llmaterial/pipeline/analyze.hpp"
#include "llmaterial/pipeline/capture_source.hpp"

namespace llmaterial::pipeline::detail {

inline double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

/// What estimate_em and make_calibration read of a measured target.
dsp::target_stats to_stats(const dsp::target_measurement& m, const dsp::decode_report& report);

/// A target measured over a capture's frames, with its completed decode report.
struct measured_stream {
  dsp::target_measurement target;
  dsp::decode_report report;
};

/// Both passes of measure_target over `source` with `processor`, in the source's layout; fills the
/// report's clipped counts. Errors name `name`.
result<measured_stream> measure_source(dsp::frame_processor& processor, capture_source& source,
                                       const measure_options& req, const dsp::target_hint* hint,
                                       const std::string& name);

/// The frame processor of `req`'s processing with the background model of `background` (streamed,
/// in its own requested or detected layout) when given; the model is also returned in `model`.
/// Adds the time spent to t.decode_ms.
result<dsp::frame_processor> make_processor(const dsp::radar_config& cfg, const measure_options& req,
                                            const capture_data* background,
                                            std::optional<dsp::background_model>& model, stage_timings& t);

}  // namespace llmaterial::pipeline::detail
