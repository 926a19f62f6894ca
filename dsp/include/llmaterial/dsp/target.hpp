#pragma once
/// Capture-level target measurement: runs frame_processor over every frame of a capture, picks
/// one target consistently across frames and aggregates the per-frame measurements into what the
/// physics (em_estimation.hpp's target_stats) and the uncertainty propagation need.
#include <optional>
#include <vector>

#include "llmaterial/dsp/error.hpp"
#include "llmaterial/dsp/frame_processor.hpp"
#include "llmaterial/dsp/frame_source.hpp"
#include "llmaterial/dsp/radar_config.hpp"
#include "llmaterial/dsp/radar_cube.hpp"

namespace llmaterial::dsp {

/// Everything measure_target can be told.
struct target_options {
  processing_options processing;
  target_window window;
  measure_options measure;
};

/// One target measured over a capture. Means are over frames; stds are frame-to-frame sample
/// standard deviations (0 for one frame). Field names follow target_stats where they overlap.
struct target_measurement {
  target_cell cell;                 ///< RD cell selected (consensus over frames)
  double range_m = 0;
  double range_std_m = 0;
  double velocity_mps = 0;
  double velocity_std_mps = 0;
  bool is_static = false;           ///< the target sits in the zero-Doppler column
  double angle_deg = 0;             ///< by target_options::measure.angle_method
  double angle_std_deg = 0;
  double angle_capon_deg = 0;       ///< mean Capon estimate
  double angle_bartlett_deg = 0;    ///< mean Bartlett estimate
  doa_method angle_method = doa_method::capon;
  bool angle_valid = false;
  double snr_linear = 0;            ///< mean over frames of peak power / noise power
  double snr_std_linear = 0;
  double snr_db = 0;                ///< 10·log10(snr_linear)
  double snr_std_db = 0;            ///< std of the per-frame SNR in dB
  double peak_power = 0;            ///< mean RD peak power (processed units)
  double noise_power = 0;           ///< mean noise power (processed units)
  int noise_cells = 0;              ///< smallest per-frame count of noise cells
  bool noise_fallback = false;      ///< any frame used the zero-Doppler median estimate
  int frames = 0;
  int num_samples = 0;              ///< N per chirp
  int num_loops = 0;                ///< L (Doppler integration)
  int num_channels = 0;             ///< virtual channels non-coherently summed in the RD map
  int integrated_samples = 0;       ///< N·L behind one channel's peak
  int azimuth_elements = 0;
  window_gains range_gains;         ///< Σw, Σw² of the range window
  window_gains doppler_gains;       ///< ... of the Doppler window
  float peak_adc_amplitude = 0;     ///< largest |I|/|Q| in the scene capture (ADC counts)
  bool at_window_edge = false;      ///< angle within edge_margin_deg of the angle window's edges
  bool at_fov_edge = false;         ///< angle within edge_margin_deg of ±fov_deg (or beyond)
  bool hint_used = false;
  bool background_subtracted = false;
  /// Components at the int16 rails over all frames (each counted once), when measured from bytes
  /// (the frame_source overload); 0 from a cube, whose decode_report already has the count.
  std::size_t clipped_components = 0;
  std::vector<frame_measurement> per_frame;
  std::vector<detection> detections; ///< CFAR detections of the last frame (for the UI)
};

/// Measures one target over all frames of `scene`. Pass 1 selects a target in every frame
/// (strongest detection in the window, preferring zero Doppler, or nearest the hint) and takes
/// the cell most frames agree on (±1 bin); pass 2 measures every frame at that cell. `background`
/// (optional) is an empty-scene model subtracted from every chirp. Not thread-safe only in that it
/// plans FFTW under the global planner mutex; independent calls may run concurrently.
/// Errors: no_target (no frame had a detection in the window / near the hint; the message names
/// the window and the strongest cell seen), mismatch (scene or background dimensions differ from
/// cfg), invalid_argument/invalid_config from frame_processor::create.
result<target_measurement> measure_target(const radar_cube& scene, const radar_config& cfg,
                                          const target_options& options = {},
                                          const background_model* background = nullptr,
                                          const target_hint* hint = nullptr);

/// The same two passes over the frames of a header-less stream, in constant memory: each frame is
/// read from `frames` and decoded fused with the windowing (process_capture in `layout`) by
/// `processor`, whose processing options and background are used; pass 2 re-reads only the frames
/// whose own pick was another cell. Bit-identical to the cube overload on the decoded capture with
/// the same options and background; also counts clipped_components. The processor is reusable
/// afterwards (its state is that of the last frame processed). Errors: as the cube overload;
/// invalid_capture for a frame of the wrong size or a layout the config cannot be decoded in;
/// what frames.frame() reports.
result<target_measurement> measure_target(frame_processor& processor, frame_source& frames,
                                          const capture_layout& layout, const target_window& window,
                                          const measure_options& measure, const target_hint* hint = nullptr);

}  // namespace llmaterial::dsp
