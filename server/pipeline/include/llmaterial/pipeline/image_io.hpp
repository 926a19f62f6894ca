#pragma once
/// Writing 2-D maps (range–Doppler, range–azimuth) as PNG heat maps a person can open, and as
/// numbers (.npy float32, .csv) for tools.
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include <tl/expected.hpp>

namespace llmaterial::pipeline {

/// A row-major map: rows × cols values with the physical axis of each dimension.
struct map2d {
  int rows = 0;
  int cols = 0;
  std::vector<float> values;       ///< rows·cols, row-major
  std::vector<double> row_axis;    ///< e.g. range_m per row
  std::vector<double> col_axis;    ///< e.g. velocity_mps or angle_deg per column
  std::string row_label;           ///< "range_m"
  std::string col_label;           ///< "velocity_mps"
};

/// Encodes an RGB image (width·height·3 bytes) as PNG (zlib-compressed, filter 0).
std::vector<unsigned char> encode_png_rgb(int width, int height, std::span<const unsigned char> rgb);

/// Heat map of 10·log10(values) with a perceptual colour scale over `dynamic_range_db` below the
/// maximum; row 0 at the bottom (near range low); cells enlarged so both sides are ≥ 256 px.
tl::expected<void, std::string> write_heatmap_png(const std::filesystem::path& path, const map2d& map,
                                                  double dynamic_range_db = 60.0);
/// NumPy .npy (format 1.0, little-endian float32, C order).
tl::expected<void, std::string> write_npy(const std::filesystem::path& path, const map2d& map);
/// CSV: a header row with the column axis, then one row per map row starting with its axis value.
tl::expected<void, std::string> write_csv(const std::filesystem::path& path, const map2d& map);

}  // namespace llmaterial::pipeline
