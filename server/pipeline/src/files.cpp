#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/image_io.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <regex>
#include <utility>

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

tl::expected<std::vector<fs::path>, std::string> capture_file_set(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return tl::unexpected("cannot read " + path.string() + ": no such file");
  if (fs::is_directory(path, ec)) return tl::unexpected("cannot read " + path.string() + ": it is a directory, not a file");
  const auto size = fs::file_size(path, ec);
  if (ec) return tl::unexpected("cannot read " + path.string() + ": " + ec.message());
  if (size == 0) return tl::unexpected("capture " + path.string() + " is empty (0 bytes)");
  std::vector<fs::path> files{path};
  // DCA1000EVM_CLI splits at maxRecFileSize without regard to frames: _Raw_0, _Raw_1, … form one stream.
  static const std::regex raw_name(R"((.*_Raw_)0\.bin)");
  std::smatch m;
  const std::string name = path.filename().string();
  if (std::regex_match(name, m, raw_name)) {
    // A continuation that is broken is an error, never a silently shorter capture (issue 11 #7):
    // a dangling link, an empty file, a directory, or a gap in the numbering.
    int last = 0;
    for (int i = 1;; ++i) {
      const fs::path next = path.parent_path() / (m[1].str() + std::to_string(i) + ".bin");
      const auto st = fs::symlink_status(next, ec);
      if (ec || !fs::exists(st)) break;
      if (fs::is_symlink(st) && !fs::exists(next, ec))
        return tl::unexpected("cannot read " + next.string() + ": a broken link (part " + std::to_string(i) + " of the capture set)");
      if (fs::is_directory(next, ec)) return tl::unexpected("cannot read " + next.string() + ": it is a directory, not a file");
      const auto part_size = fs::file_size(next, ec);
      if (ec) return tl::unexpected("cannot read " + next.string() + ": " + ec.message());
      if (part_size == 0)
        return tl::unexpected("capture part " + next.string() + " is empty (0 bytes): the set " + name + ", … would lose its data after it");
      files.push_back(next);
      last = i;
      if (i > 100000) break;  // a bound, whatever the folder holds
    }
    // A later part after the gap means one is missing.
    for (int k = last + 2; k <= last + 16; ++k) {
      const fs::path later = path.parent_path() / (m[1].str() + std::to_string(k) + ".bin");
      if (fs::exists(fs::symlink_status(later, ec)))
        return tl::unexpected("the capture set " + name + " has a gap: " + later.filename().string() + " exists but " +
                              m[1].str() + std::to_string(last + 1) + ".bin does not");
    }
  }
  return files;
}

tl::expected<capture_bytes, std::string> read_capture_files(const fs::path& path) {
  // 16 GiB: far beyond any tabletop capture, but a bound all the same.
  constexpr std::size_t max_capture = std::size_t{16} << 30;
  auto files = capture_file_set(path);
  if (!files) return tl::unexpected(files.error());
  capture_bytes out;
  for (const auto& f : *files) {
    auto part = read_binary(f, max_capture);
    if (!part) return tl::unexpected(part.error());
    if (out.bytes.empty()) out.bytes = std::move(*part);
    else out.bytes.insert(out.bytes.end(), part->begin(), part->end());
  }
  out.files = std::move(*files);
  return out;
}

// ---- file_frame_source

struct file_frame_source::part {
  std::string path;
  int fd = -1;
  std::uint64_t begin = 0;  // stream offset of the file's first byte
  std::uint64_t size = 0;
  part(std::string p, int f, std::uint64_t b, std::uint64_t s) : path(std::move(p)), fd(f), begin(b), size(s) {}
  part(part&& o) noexcept : path(std::move(o.path)), fd(std::exchange(o.fd, -1)), begin(o.begin), size(o.size) {}
  part& operator=(part&& o) noexcept {
    if (this != &o) {
      if (fd >= 0) ::close(fd);
      path = std::move(o.path);
      fd = std::exchange(o.fd, -1);
      begin = o.begin;
      size = o.size;
    }
    return *this;
  }
  ~part() {
    if (fd >= 0) ::close(fd);
  }
};

file_frame_source::file_frame_source(std::vector<part> parts, std::size_t bytes_per_frame)
    : parts_(std::move(parts)), bytes_per_frame_(bytes_per_frame) {
  for (const auto& p : parts_) stream_bytes_ += p.size;
}
file_frame_source::file_frame_source(file_frame_source&&) noexcept = default;
file_frame_source& file_frame_source::operator=(file_frame_source&&) noexcept = default;
file_frame_source::~file_frame_source() = default;

result<file_frame_source> file_frame_source::open(std::span<const std::string> files, std::size_t bytes_per_frame) {
  std::vector<part> parts;
  std::uint64_t at = 0;
  for (const auto& f : files) {
    const int fd = ::open(f.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) return fail(error_kind::io, "cannot read " + f + ": " + std::strerror(errno));
    const off_t size = ::lseek(fd, 0, SEEK_END);
    if (size < 0) {
      const int e = errno;
      ::close(fd);
      return fail(error_kind::io, "cannot read " + f + ": " + std::strerror(e));
    }
    // Frames are read in order (pass 1), then a few again: tell the kernel to read ahead.
    ::posix_fadvise(fd, 0, 0, POSIX_FADV_SEQUENTIAL);
    parts.emplace_back(f, fd, at, static_cast<std::uint64_t>(size));
    at += static_cast<std::uint64_t>(size);
  }
  return file_frame_source(std::move(parts), bytes_per_frame);
}

std::uint64_t file_frame_source::stream_bytes() const noexcept { return stream_bytes_; }
std::size_t file_frame_source::frames() const noexcept {
  return bytes_per_frame_ ? static_cast<std::size_t>(stream_bytes_ / bytes_per_frame_) : 0;
}
std::size_t file_frame_source::bytes_per_frame() const noexcept { return bytes_per_frame_; }

dsp::result<void> file_frame_source::read(std::uint64_t at, std::span<std::byte> out) const {
  if (at + out.size() > stream_bytes_) {
    return dsp::fail(dsp::error_kind::invalid_argument, "read of " + std::to_string(out.size()) + " bytes at stream offset " +
                                                            std::to_string(at) + " beyond the stream's " +
                                                            std::to_string(stream_bytes_) + " bytes");
  }
  std::size_t done = 0;
  for (const auto& p : parts_) {
    if (done == out.size()) break;
    const std::uint64_t pos = at + done;
    if (pos >= p.begin + p.size) continue;
    std::uint64_t off = pos - p.begin;
    std::size_t want = static_cast<std::size_t>(std::min<std::uint64_t>(out.size() - done, p.size - off));
    while (want > 0) {
      const ssize_t n = ::pread(p.fd, out.data() + done, want, static_cast<off_t>(off));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        return dsp::fail(dsp::error_kind::invalid_capture,
                         "cannot read " + p.path + " at byte offset " + std::to_string(off) + ": " +
                             (n < 0 ? std::string(std::strerror(errno)) : std::string("the file is shorter than when it was opened")));
      }
      done += static_cast<std::size_t>(n);
      off += static_cast<std::uint64_t>(n);
      want -= static_cast<std::size_t>(n);
    }
  }
  return {};
}

dsp::result<std::span<const std::byte>> file_frame_source::frame(std::size_t index) {
  if (index >= frames()) {
    return dsp::fail(dsp::error_kind::invalid_argument, "frame " + std::to_string(index) + " requested from a stream of " +
                                                            std::to_string(frames()) + " frames");
  }
  buffer_.resize(bytes_per_frame_);  // once: every frame has this size
  auto r = read(static_cast<std::uint64_t>(index) * bytes_per_frame_, buffer_);
  if (!r) return tl::unexpected(r.error());
  return std::span<const std::byte>(buffer_);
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
  auto files = capture_file_set(path);
  if (!files) return fail(error_kind::io, files.error());
  capture_data c;
  c.name = path.string();
  for (const auto& f : *files) c.files.push_back(f.string());
  c.from_files = true;
  return c;
}

result<std::vector<std::byte>> capture_stream_bytes(const capture_data& capture) {
  if (!capture.from_files) return capture.bytes;
  auto src = file_frame_source::open(capture.files, 0);
  if (!src) return tl::unexpected(src.error());
  std::vector<std::byte> bytes(static_cast<std::size_t>(src->stream_bytes()));
  if (auto r = src->read(0, bytes); !r) return tl::unexpected(from_dsp(r.error(), capture.name));
  return bytes;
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
