#include "llmaterial/server/files.hpp"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <regex>

namespace llmaterial::server {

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

}  // namespace llmaterial::server
