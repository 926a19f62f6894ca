#include "llmaterial/pipeline/image_io.hpp"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <sstream>

#include "llmaterial/pipeline/files.hpp"

namespace llmaterial::pipeline {

namespace {

void put_u32_be(std::vector<unsigned char>& out, std::uint32_t v) {
  out.push_back(static_cast<unsigned char>(v >> 24));
  out.push_back(static_cast<unsigned char>(v >> 16));
  out.push_back(static_cast<unsigned char>(v >> 8));
  out.push_back(static_cast<unsigned char>(v));
}

void put_chunk(std::vector<unsigned char>& out, const char type[4], const std::vector<unsigned char>& data) {
  put_u32_be(out, static_cast<std::uint32_t>(data.size()));
  const std::size_t start = out.size();
  out.insert(out.end(), type, type + 4);
  out.insert(out.end(), data.begin(), data.end());
  const auto crc = crc32(0L, out.data() + start, static_cast<uInt>(out.size() - start));
  put_u32_be(out, static_cast<std::uint32_t>(crc));
}

// Samples of the viridis colour map (perceptually uniform, readable in greyscale).
constexpr std::array<std::array<unsigned char, 3>, 9> viridis{{{68, 1, 84},
                                                              {71, 44, 122},
                                                              {59, 81, 139},
                                                              {44, 113, 142},
                                                              {33, 144, 141},
                                                              {39, 173, 129},
                                                              {92, 200, 99},
                                                              {170, 220, 50},
                                                              {253, 231, 37}}};

std::array<unsigned char, 3> colour(double t) {
  t = std::clamp(t, 0.0, 1.0) * (viridis.size() - 1);
  const std::size_t i = std::min<std::size_t>(static_cast<std::size_t>(t), viridis.size() - 2);
  const double f = t - static_cast<double>(i);
  std::array<unsigned char, 3> c{};
  for (int k = 0; k < 3; ++k) c[k] = static_cast<unsigned char>(std::lround(viridis[i][k] * (1 - f) + viridis[i + 1][k] * f));
  return c;
}

}  // namespace

std::vector<unsigned char> encode_png_rgb(int width, int height, std::span<const unsigned char> rgb) {
  std::vector<unsigned char> raw;
  raw.reserve(static_cast<std::size_t>(height) * (1 + 3 * static_cast<std::size_t>(width)));
  for (int y = 0; y < height; ++y) {
    raw.push_back(0);  // filter: none
    const auto* row = rgb.data() + static_cast<std::size_t>(y) * width * 3;
    raw.insert(raw.end(), row, row + static_cast<std::size_t>(width) * 3);
  }
  uLongf zlen = compressBound(static_cast<uLong>(raw.size()));
  std::vector<unsigned char> z(zlen);
  compress2(z.data(), &zlen, raw.data(), static_cast<uLong>(raw.size()), 6);
  z.resize(zlen);

  std::vector<unsigned char> png{0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::vector<unsigned char> ihdr;
  put_u32_be(ihdr, static_cast<std::uint32_t>(width));
  put_u32_be(ihdr, static_cast<std::uint32_t>(height));
  ihdr.insert(ihdr.end(), {8, 2, 0, 0, 0});  // 8-bit, RGB, deflate, filter 0, no interlace
  put_chunk(png, "IHDR", ihdr);
  put_chunk(png, "IDAT", z);
  put_chunk(png, "IEND", {});
  return png;
}

tl::expected<void, std::string> write_heatmap_png(const std::filesystem::path& path, const map2d& map,
                                                  double dynamic_range_db) {
  if (map.rows <= 0 || map.cols <= 0 || map.values.size() != static_cast<std::size_t>(map.rows) * map.cols) {
    return tl::unexpected("cannot write " + path.string() + ": empty or inconsistent map");
  }
  std::vector<double> db(map.values.size());
  double top = -1e300;
  for (std::size_t i = 0; i < db.size(); ++i) {
    db[i] = 10.0 * std::log10(std::max<double>(map.values[i], 1e-30));
    top = std::max(top, db[i]);
  }
  const int sx = std::max(1, (256 + map.cols - 1) / map.cols);
  const int sy = std::max(1, (256 + map.rows - 1) / map.rows);
  const int width = map.cols * sx, height = map.rows * sy;
  std::vector<unsigned char> rgb(static_cast<std::size_t>(width) * height * 3);
  for (int y = 0; y < height; ++y) {
    const int r = map.rows - 1 - y / sy;  // near range at the bottom
    for (int x = 0; x < width; ++x) {
      const int c = x / sx;
      const auto col = colour(1.0 + (db[static_cast<std::size_t>(r) * map.cols + c] - top) / dynamic_range_db);
      auto* px = &rgb[(static_cast<std::size_t>(y) * width + x) * 3];
      px[0] = col[0];
      px[1] = col[1];
      px[2] = col[2];
    }
  }
  const auto png = encode_png_rgb(width, height, rgb);
  return write_file_atomic(path, png.data(), png.size());
}

tl::expected<void, std::string> write_npy(const std::filesystem::path& path, const map2d& map) {
  std::ostringstream hdr;
  hdr << "{'descr': '<f4', 'fortran_order': False, 'shape': (" << map.rows << ", " << map.cols << "), }";
  std::string h = hdr.str();
  // Header length (magic 6 + version 2 + len 2 + text) padded with spaces to a multiple of 64, ending in \n.
  const std::size_t total = 10 + h.size() + 1;
  h.append((64 - total % 64) % 64, ' ');
  h.push_back('\n');
  std::string out("\x93NUMPY\x01\x00", 8);
  out.push_back(static_cast<char>(h.size() & 0xff));
  out.push_back(static_cast<char>(h.size() >> 8));
  out += h;
  out.append(reinterpret_cast<const char*>(map.values.data()), map.values.size() * sizeof(float));
  return write_file_atomic(path, out.data(), out.size());
}

tl::expected<void, std::string> write_csv(const std::filesystem::path& path, const map2d& map) {
  std::ostringstream os;
  os.precision(7);
  os << map.row_label << "\\" << map.col_label;
  for (int c = 0; c < map.cols; ++c) os << "," << (c < static_cast<int>(map.col_axis.size()) ? map.col_axis[c] : c);
  os << "\n";
  for (int r = 0; r < map.rows; ++r) {
    os << (r < static_cast<int>(map.row_axis.size()) ? map.row_axis[r] : r);
    for (int c = 0; c < map.cols; ++c) os << "," << map.values[static_cast<std::size_t>(r) * map.cols + c];
    os << "\n";
  }
  const std::string s = os.str();
  return write_file_atomic(path, s.data(), s.size());
}

}  // namespace llmaterial::pipeline
