#pragma once
/// Per-frame radar processing: windowed range FFT, complex background subtraction, Doppler FFT,
/// TDM-MIMO Doppler-phase compensation, range–Doppler (RD) and range–azimuth (RA) power maps,
/// 2-D CFAR with peak grouping, target selection and per-frame target measurement (sub-bin
/// range, Doppler, Capon/Bartlett angle, SNR). FFTW single-precision plans and every work buffer
/// are made once in create(); the per-frame calls do not allocate.
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "llmaterial/dsp/beamforming.hpp"
#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/cfar.hpp"
#include "llmaterial/dsp/error.hpp"
#include "llmaterial/dsp/frame_source.hpp"
#include "llmaterial/dsp/radar_config.hpp"
#include "llmaterial/dsp/radar_cube.hpp"
#include "llmaterial/dsp/window.hpp"

namespace llmaterial::dsp {

namespace detail {
/// Decoder of one per-RX block of a non-interleaved capture layout (one chirp of one RX:
/// `samples` complex samples from 4·samples bytes); returns its components at the int16 rails.
/// Defined with the other decoders in capture_codec.cpp; frame_processor::process_capture uses it.
using block_row_decoder = std::size_t (*)(const std::byte* in, cfloat* out, std::size_t samples) noexcept;
/// nullptr for the channel-interleaved layouts, whose RX blocks are not contiguous.
block_row_decoder block_row_decoder_for(const capture_layout& layout) noexcept;
}  // namespace detail

/// The one mutex guarding FFTW planning (plan creation and destruction are not thread-safe in
/// FFTW). Any code in the process that makes or destroys fftwf plans must hold it.
std::mutex& fftw_planner_mutex();

/// Processing settings. Calibration and measurement must use identical settings
/// (conventions.md §3): processing_id() names the ones that change the SNR scale.
struct processing_options {
  window_kind range_window = window_kind::hann;
  window_kind doppler_window = window_kind::hann;
  bool tdm_compensation = true;  ///< rotate slot k by exp(−j·2π·f_D·k·Tc) before angle processing
  int angle_fft_size = 64;       ///< zero-padded azimuth FFT of the RA map and detection angles
  bool capon_ra_map = false;     ///< RA map by Capon per range bin (per-loop snapshots) instead of FFT
  double capon_loading = capon_default_loading;  ///< relative diagonal loading (beamforming.hpp)
  /// CFAR on the RD map; looks = 0 means "number of virtual channels" (the RD map is their
  /// non-coherent sum, so its noise is Gamma(V)).
  cfar_options cfar = [] {
    cfar_options c;
    c.looks = 0;
    return c;
  }();
  /// Range interval whose cells may serve as noise cells; 0 = automatic: from bin 2 (skips the
  /// DC/leakage bins) to the 80 % IF range (the anti-alias filter lowers the floor above it).
  double noise_min_range_m = 0;
  double noise_max_range_m = 0;
  int zero_doppler_guard = 1;  ///< Doppler columns each side of zero Doppler excluded from noise
  bool fftw_measure = false;   ///< FFTW_MEASURE planning (slower create(), faster frames)
};

/// Short text naming the settings that change processed power ("hann/hann/tdm/...").
std::string processing_id(const processing_options& options);

/// Mean windowed range response of an empty scene (complex, per virtual channel and sample /
/// range bin), subtracted from every chirp. Built once from a background capture.
class background_model {
 public:
  int channels() const { return channels_; }
  int samples() const { return samples_; }
  window_kind window() const { return window_; }
  int chirps_averaged() const { return chirps_; }  ///< frames × loops
  /// Mean of the windowed chirps in time, channel-major (channels × samples): lets the sub-bin
  /// range refinement subtract the background at a fractional bin exactly.
  std::span<const cfloat> mean_windowed_chirp() const { return time_; }
  /// Its N-point FFT: the mean windowed range spectrum (channels × range bins).
  std::span<const cfloat> mean_spectrum() const { return spectrum_; }

 private:
  friend result<background_model> build_background_model(const radar_cube&, const radar_config&, window_kind);
  friend result<background_model> build_background_model(frame_source&, const radar_config&, const capture_layout&,
                                                          window_kind);
  template <class ChirpAt>
  static background_model from_chirps(int channels, int samples, int frames, int loops, window_kind window,
                                      ChirpAt&& chirp_at);
  int channels_ = 0, samples_ = 0, chirps_ = 0;
  window_kind window_ = window_kind::hann;
  std::vector<cfloat> time_, spectrum_;
};

/// Complex mean over all frames and loops of the windowed range spectrum per (channel, range bin)
/// of an empty-scene capture. Never a mean over one frame's chirps of the scene itself: that
/// would erase the static objects we measure. Errors: mismatch when the cube's channels or
/// samples differ from the config; invalid_argument for an empty cube.
result<background_model> build_background_model(const radar_cube& background, const radar_config& cfg,
                                                 window_kind range_window = window_kind::hann);

/// The same model from the frames of a header-less empty-scene stream, decoded one frame at a
/// time in `layout` into one reused frame buffer: bit-identical to build_background_model of the
/// decoded cube, in memory of one frame. Errors: invalid_argument for a source without frames;
/// invalid_capture as decode_frame (a frame of the wrong size, a layout the config cannot be
/// decoded in); what the source's frame() reports.
result<background_model> build_background_model(frame_source& background, const radar_config& cfg,
                                                 const capture_layout& layout,
                                                 window_kind range_window = window_kind::hann);

/// A row-major power map with its axes.
struct power_map {
  int rows = 0;  ///< range bins
  int cols = 0;  ///< Doppler bins (RD) or angle columns (RA)
  std::vector<float> values;
  float operator()(int r, int c) const { return values[static_cast<std::size_t>(r) * cols + c]; }
};

/// One CFAR detection of the RD map, with physical coordinates.
struct detection {
  int range_bin = 0;
  int doppler_bin = 0;   ///< zero Doppler is num_loops/2
  double range_m = 0;
  double velocity_mps = 0;
  double angle_deg = 0;  ///< zero-padded-FFT Bartlett peak (parabolic interpolation), TDM-compensated
  bool angle_valid = false;
  float power = 0;       ///< RD-map power
  float threshold = 0;   ///< CFAR threshold it crossed
};

/// Where to look for the target when no hint is given (conventions.md: static tabletop objects).
struct target_window {
  double min_range_m = 0.2;
  double max_range_m = 5.0;
  double min_angle_deg = -60;
  double max_angle_deg = 60;
  bool prefer_static = true;  ///< take the strongest zero-Doppler detection when there is one
};

/// Caller-given hint: look for the strongest detection near it (replaces the window's limits).
struct target_hint {
  double range_m = 0;
  std::optional<double> angle_deg;
  double range_tolerance_m = 0.15;
  double angle_tolerance_deg = 10;
};

/// An RD cell chosen as the target.
struct target_cell {
  int range_bin = 0;
  int doppler_bin = 0;
};

/// Settings of the per-frame target measurement.
struct measure_options {
  doa_method angle_method = doa_method::capon;  ///< which estimate becomes angle_deg
  doa_options doa;                              ///< grid and refinement
  int search_range_bins = 1;    ///< re-find the peak within ± this many range bins of the cell
  int search_doppler_bins = 1;  ///< ... and Doppler bins (not for a zero-Doppler cell)
  double range_tolerance_bins = 1e-4;  ///< golden-section stopping width of the sub-bin search
  double edge_margin_deg = 5;   ///< flag angles this close to the window edge or the FoV
  double fov_deg = 60;
};

/// One frame's measurement of the target.
struct frame_measurement {
  int range_bin = 0;             ///< integer RD cell after re-peaking
  int doppler_bin = 0;
  double range_bin_frac = 0;     ///< refined fractional range bin
  double range_m = 0;
  double doppler_bin_frac = 0;   ///< parabolic-interpolated Doppler bin (zero_doppler_bin for static)
  double velocity_mps = 0;       ///< 0 for a target in the zero-Doppler bin
  bool is_static = false;
  double angle_deg = 0;          ///< by measure_options::angle_method
  double angle_capon_deg = 0;
  double angle_bartlett_deg = 0;
  bool angle_valid = false;      ///< false when the array has fewer than 2 azimuth elements
  bool angle_at_search_edge = false;
  double peak_power = 0;         ///< RD power at (fractional range, Doppler bin), exact DTFT
  double noise_power = 0;        ///< mean power of target-free RD cells
  double snr_linear = 0;
  double snr_db = 0;
  int noise_cells = 0;
  bool noise_fallback = false;   ///< too few RD cells: zero-Doppler range cells, median/ln 2 style
};

/// Processes frames of one radar config. Movable, not copyable, not thread-safe: one per worker
/// thread. All sizes are fixed in create(); process(), process_capture(), measure(),
/// select_target() and compute_ra_map() do not allocate.
class frame_processor {
 public:
  /// Plans FFTs (under fftw_planner_mutex()) and sizes every buffer. `background` is copied.
  /// Errors: invalid_config for a config without samples/loops/channels; invalid_argument for bad
  /// options (angle_fft_size < 2 or not covering the array, CFAR options); mismatch for a
  /// background of other dimensions or window.
  static result<frame_processor> create(const radar_config& cfg, const processing_options& options = {},
                                        const background_model* background = nullptr);
  frame_processor(frame_processor&&) noexcept;
  frame_processor& operator=(frame_processor&&) noexcept;
  ~frame_processor();

  /// Replaces the background (no allocation). Errors: mismatch on dimensions or window.
  result<void> set_background(const background_model& background);
  void clear_background();
  bool has_background() const;

  /// Range FFT → background subtraction → Doppler FFT → RD map → CFAR (+ detection angles) for
  /// one frame of loops × channels × samples (radar_cube::frame(f)). The RA map is not computed
  /// here (compute_ra_map). Errors: invalid_argument on a size mismatch.
  result<void> process(std::span<const cfloat> frame);

  /// process() of the frame decode_frame(frame_bytes, cfg, layout, ·) would give (capture.hpp:
  /// one header-less frame of int16 bytes), with the decode fused into the windowing pass: no
  /// intermediate complex cube. Returns the number of components at the int16 rails, as
  /// decode_frame. Errors: as decode_frame (invalid_capture on a size mismatch or a layout the
  /// config cannot be decoded in). Channel-interleaved layouts decode into a staging frame first
  /// (allocated by their first call).
  result<std::size_t> process_capture(std::span<const std::byte> frame_bytes, const capture_layout& layout);

  /// Strongest detection of the last processed frame inside `window` (or near `hint`).
  /// Errors: no_target, saying what was searched and the strongest cell seen there.
  result<target_cell> select_target(const target_window& window, const target_hint* hint = nullptr) const;

  /// Measures the target near `cell` in the last processed frame: re-peak, sub-bin range (golden
  /// section on the exact DTFT power), Doppler interpolation, Capon and Bartlett angle on per-loop
  /// snapshots at the fractional range bin (TDM-compensated), SNR against target-free cells.
  frame_measurement measure(const target_cell& cell, const measure_options& options = {});

  /// RA map of the last processed frame at `doppler_bin` (default: zero Doppler).
  void compute_ra_map(std::optional<int> doppler_bin = std::nullopt);

  const power_map& rd_map() const;  ///< range × Doppler, Σ over virtual channels of |X|²
  const power_map& ra_map() const;  ///< range × angle column (Bartlett |aᴴx|²/n² or Capon)
  std::span<const detection> detections() const;  ///< grouped CFAR detections, last frame
  bool detections_overflowed() const;
  std::span<const double> range_axis_m() const;     ///< per RD/RA row
  std::span<const double> velocity_axis_mps() const;///< per RD column
  std::span<const double> angle_axis_deg() const;   ///< per RA column (asin of the FFT's u grid)
  int zero_doppler_bin() const;                     ///< num_loops/2
  /// Largest |I| or |Q| of the last frame (ADC counts; the rails are ±32768).
  float peak_adc_amplitude() const;
  const linear_array& azimuth() const;              ///< the azimuth ULA used for angles
  const cfar_detector& cfar() const;
  const processing_options& options() const;
  window_gains range_window_gains() const;
  window_gains doppler_window_gains() const;
  int num_samples() const;
  int num_loops() const;
  int num_channels() const;
  /// The CLI's edge test: within `margin_deg` of [min, max] of the window or of ±fov_deg.
  static bool angle_near_edge(double angle_deg, const target_window& window, double margin_deg, double fov_deg);

 private:
  struct impl;
  explicit frame_processor(std::unique_ptr<impl> p);
  template <class Chirp>
  static void impl_run(impl& s, Chirp&& chirp);  // the per-channel FFT chain of process*()
  template <class Window>
  static void impl_run_fused(impl& s, Window&& window);
  result<void> detect_frame();                   // CFAR and detection angles of the RD map
  std::unique_ptr<impl> p_;
};

}  // namespace llmaterial::dsp
