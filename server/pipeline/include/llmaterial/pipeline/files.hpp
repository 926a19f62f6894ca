#pragma once
/// Reading the user's files: radar .cfg text and captures (a DCA1000 `_Raw_0.bin` is joined with
/// its `_Raw_1.bin, _Raw_2.bin, …` siblings into one stream, formats.md §2.1).
#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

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

/// Writes bytes atomically (temporary file + rename), so a crash never leaves half a file.
tl::expected<void, std::string> write_file_atomic(const std::filesystem::path& path, const void* data,
                                                  std::size_t size);

// ---- The CLI's (and replay's) file edge of the typed pipeline: files in, structs out.

/// read_capture_files as capture_data (name = the path). Errors: io.
result<capture_data> read_capture(const std::filesystem::path& path);
/// Reads and parses a .cfg file. Errors: io, invalid_config (with the line).
result<dsp::radar_config> read_config(const std::filesystem::path& path);
/// Loads a calibration JSON file. Errors: io, invalid_argument naming the field.
result<dsp::calibration> read_calibration(const std::filesystem::path& path);
/// Writes a calibration JSON file atomically. Errors: io.
result<void> write_calibration(const dsp::calibration& cal, const std::filesystem::path& path);
/// Writes rd_map and ra_map as PNG, .npy and CSV into `dir` (created). Errors: io.
result<void> write_maps(const std::filesystem::path& dir, const analysis_maps& maps);

}  // namespace llmaterial::pipeline
