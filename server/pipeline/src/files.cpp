#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/image_io.hpp"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <regex>

namespace llmaterial::pipeline {

namespace fs = std::filesystem;

namespace {

tl::expected<std::vector<std::byte>, std::string> read_binary(const fs::path& path, std::size_t max_bytes) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return tl::unexpected("cannot read " + path.string() + ": no such file");
  if (fs::is_directory(path, ec)) return tl::unexpected("cannot read " + path.string() + ": it is a directory, not a file");
  const auto size = fs::file_size(path, ec);
  if (ec) return tl::unexpected("cannot read " + path.string() + ": " + ec.message());
  if (size > max_bytes) {
    return tl::unexpected("cannot read " + path.string() + ": " + std::to_string(size) + " bytes is more than the limit of " +
                          std::to_string(max_bytes) + " bytes");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return tl::unexpected("cannot read " + path.string() + ": " + std::strerror(errno));
  std::vector<std::byte> data(size);
  in.read(reinterpret_cast<char*>(data.data()), static_cast<std::streamsize>(size));
  if (static_cast<std::size_t>(in.gcount()) != size) {
    return tl::unexpected("cannot read " + path.string() + ": short read (" + std::to_string(in.gcount()) + " of " +
                          std::to_string(size) + " bytes)");
  }
  return data;
}

}  // namespace

tl::expected<std::vector<std::byte>, std::string> read_file_bytes(const fs::path& path, std::size_t max_bytes) {
  return read_binary(path, max_bytes);
}

tl::expected<std::string, std::string> read_text_file(const fs::path& path, std::size_t max_bytes) {
  auto data = read_binary(path, max_bytes);
  if (!data) return tl::unexpected(data.error());
  return std::string(reinterpret_cast<const char*>(data->data()), data->size());
}

tl::expected<capture_bytes, std::string> read_capture_files(const fs::path& path) {
  // 16 GiB: far beyond any tabletop capture, but a bound all the same.
  constexpr std::size_t max_capture = std::size_t{16} << 30;
  capture_bytes out;
  auto first = read_binary(path, max_capture);
  if (!first) return tl::unexpected(first.error());
  if (first->empty()) return tl::unexpected("capture " + path.string() + " is empty (0 bytes)");
  out.bytes = std::move(*first);
  out.files.push_back(path);
  // DCA1000EVM_CLI splits at maxRecFileSize without regard to frames: _Raw_0, _Raw_1, … form one stream.
  static const std::regex raw_name(R"((.*_Raw_)0\.bin)");
  std::smatch m;
  const std::string name = path.filename().string();
  if (std::regex_match(name, m, raw_name)) {
    for (int i = 1;; ++i) {
      const fs::path next = path.parent_path() / (m[1].str() + std::to_string(i) + ".bin");
      std::error_code ec;
      if (!fs::exists(next, ec)) break;
      auto part = read_binary(next, max_capture);
      if (!part) return tl::unexpected(part.error());
      out.bytes.insert(out.bytes.end(), part->begin(), part->end());
      out.files.push_back(next);
    }
  }
  return out;
}

tl::expected<void, std::string> write_file_atomic(const fs::path& path, const void* data, std::size_t size) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return tl::unexpected("cannot write " + tmp.string() + ": " + std::strerror(errno));
    out.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
    out.flush();
    if (!out) return tl::unexpected("cannot write " + tmp.string() + ": " + std::strerror(errno));
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    return tl::unexpected("cannot write " + path.string() + ": " + ec.message());
  }
  return {};
}

result<capture_data> read_capture(const fs::path& path) {
  auto bytes = read_capture_files(path);
  if (!bytes) return fail(error_kind::io, bytes.error());
  capture_data c;
  c.bytes = std::move(bytes->bytes);
  c.name = path.string();
  for (const auto& f : bytes->files) c.files.push_back(f.string());
  return c;
}

result<dsp::radar_config> read_config(const fs::path& path) {
  auto text = read_text_file(path);
  if (!text) return fail(error_kind::io, text.error());
  return parse_config(*text, path.string());
}

result<dsp::calibration> read_calibration(const fs::path& path) {
  auto text = read_text_file(path);
  if (!text) return fail(error_kind::io, text.error());
  nlohmann::json j = nlohmann::json::parse(*text, nullptr, false);
  if (j.is_discarded()) return fail(error_kind::invalid_argument, "calibration is not valid JSON", path.string());
  auto c = calibration_from_json(j, path.string());
  if (!c) return fail(error_kind::invalid_argument, c.error());
  return std::move(*c);
}

result<void> write_calibration(const dsp::calibration& cal, const fs::path& path) {
  const std::string text = calibration_to_json(cal).dump(2) + "\n";
  auto r = write_file_atomic(path, text.data(), text.size());
  if (!r) return fail(error_kind::io, r.error());
  return {};
}

result<void> write_maps(const fs::path& dir, const analysis_maps& maps) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return fail(error_kind::io, "cannot create maps directory " + dir.string() + ": " + ec.message());
  for (const auto& [name, map] : {std::pair{"rd_map", &maps.rd}, std::pair{"ra_map", &maps.ra}}) {
    for (auto res : {write_heatmap_png(dir / (std::string(name) + ".png"), *map), write_npy(dir / (std::string(name) + ".npy"), *map),
                     write_csv(dir / (std::string(name) + ".csv"), *map)}) {
      if (!res) return fail(error_kind::io, res.error());
    }
  }
  return {};
}

}  // namespace llmaterial::pipeline
