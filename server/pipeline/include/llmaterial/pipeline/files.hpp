#pragma once
/// Reading the user's files: radar .cfg text and captures (a DCA1000 `_Raw_0.bin` is joined with
/// its `_Raw_1.bin, _Raw_2.bin, …` siblings into one stream, formats.md §2.1). Captures are read
/// frame by frame (file_frame_source), so their length never sets the memory used.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "llmaterial/dsp/frame_source.hpp"

#include <tl/expected.hpp>

#include "llmaterial/pipeline/analyze.hpp"

namespace llmaterial::pipeline {

/// A capture stream and the files it came from.
struct capture_bytes {
  std::vector<std::byte> bytes;
  std::vector<std::filesystem::path> files;  ///< in stream order
};

/// Reads a whole text file. Errors: "cannot read FILE: reason".
tl::expected<std::string, std::string> read_text_file(const std::filesystem::path& path,
                                                      std::size_t max_bytes = 1 << 20);

/// Reads a whole binary file of at most `max_bytes`. Errors name the file and the reason.
tl::expected<std::vector<std::byte>, std::string> read_file_bytes(const std::filesystem::path& path,
                                                                  std::size_t max_bytes = std::size_t{256} << 20);

/// Reads a capture; `X_Raw_0.bin` pulls in `X_Raw_1.bin`, … while they exist.
/// Errors: missing/unreadable file, a directory, an empty file (says which).
tl::expected<capture_bytes, std::string> read_capture_files(const std::filesystem::path& path);

/// The files of a capture set: `path`, and for `X_Raw_0.bin` its `X_Raw_1.bin`, … while they
/// exist. Errors as read_capture_files (missing, a directory, an empty first file); reads nothing.
tl::expected<std::vector<std::filesystem::path>, std::string> capture_file_set(const std::filesystem::path& path);

/// The frames of a capture stream on disk: `files` read as one concatenated stream (a `_Raw_N`
/// set split anywhere, even inside a frame), each frame read (pread) into one reused buffer, so
/// memory is one frame whatever the length. Bytes after the last complete frame are not frames.
/// Movable, not copyable, not thread-safe (one per user); the files stay open while it lives.
class file_frame_source final : public dsp::frame_source {
 public:
  /// Opens every file and takes its size now. Errors: io naming the file.
  static result<file_frame_source> open(std::span<const std::string> files, std::size_t bytes_per_frame);
  file_frame_source(file_frame_source&&) noexcept;
  file_frame_source& operator=(file_frame_source&&) noexcept;
  ~file_frame_source() override;

  std::uint64_t stream_bytes() const noexcept;
  std::size_t frames() const noexcept override;
  std::size_t bytes_per_frame() const noexcept override;
  /// Errors: invalid_argument for an index out of range; invalid_capture when a read fails or
  /// comes back short (the file changed since open), naming the file and offset.
  dsp::result<std::span<const std::byte>> frame(std::size_t index) override;
  /// Reads out.size() bytes at stream offset `at` (across file boundaries). Errors as frame().
  dsp::result<void> read(std::uint64_t at, std::span<std::byte> out) const;

 private:
  struct part;
  explicit file_frame_source(std::vector<part> parts, std::size_t bytes_per_frame);
  std::vector<part> parts_;
  std::uint64_t stream_bytes_ = 0;
  std::size_t bytes_per_frame_ = 0;
  std::vector<std::byte> buffer_;
};

/// Writes bytes atomically (temporary file + rename), so a crash never leaves half a file.
tl::expected<void, std::string> write_file_atomic(const std::filesystem::path& path, const void* data,
                                                  std::size_t size);

// ---- The CLI's (and replay's) file edge of the typed pipeline: files in, structs out.

/// A file-backed capture_data (name = the path, files = capture_file_set, from_files = true):
/// nothing is read until it is analysed, frame by frame. Errors: io (missing file, a directory,
/// an empty first file).
result<capture_data> read_capture(const std::filesystem::path& path);
/// The capture's stream bytes in memory (the files joined, for a file-backed one; a copy of
/// `bytes` otherwise): for callers that need the whole stream, not for analysis. Errors: io.
result<std::vector<std::byte>> capture_stream_bytes(const capture_data& capture);
/// Reads and parses a .cfg file. Errors: io, invalid_config (with the line).
result<dsp::radar_config> read_config(const std::filesystem::path& path);
/// Loads a calibration JSON file. Errors: io, invalid_argument naming the field.
result<dsp::calibration> read_calibration(const std::filesystem::path& path);
/// Writes a calibration JSON file atomically. Errors: io.
result<void> write_calibration(const dsp::calibration& cal, const std::filesystem::path& path);
/// Writes rd_map and ra_map as PNG, .npy and CSV into `dir` (created). Errors: io.
result<void> write_maps(const std::filesystem::path& dir, const analysis_maps& maps);

}  // namespace llmaterial::pipeline
