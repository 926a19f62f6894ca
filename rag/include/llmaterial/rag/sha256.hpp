#pragma once
/// SHA-256 (FIPS 180-4) for content hashes, so nothing needs OpenSSL (content hashes, the daemon's input hashes).
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

namespace llmaterial::rag::detail {

/// Incremental SHA-256. Not thread-safe per object; objects are independent. Uses the CPU's SHA
/// extensions (x86 SHA-NI) when it has them, the portable FIPS 180-4 code otherwise.
class sha256 {
 public:
  sha256() noexcept;
  struct portable_tag {};
  /// Always the portable code (tests compare the two).
  explicit sha256(portable_tag) noexcept;
  void update(std::span<const std::byte> data) noexcept;
  /// Finishes the hash; the object must not be updated afterwards.
  std::array<std::uint8_t, 32> finish() noexcept;

 private:
  void blocks(const std::uint8_t* p, std::size_t n) noexcept;
  bool portable_ = false;
  std::array<std::uint32_t, 8> h_;
  std::array<std::uint8_t, 64> buf_{};
  std::size_t buffered_ = 0;
  std::uint64_t total_bytes_ = 0;
};

/// Lower-case hex SHA-256 of `data` (64 characters).
std::string sha256_hex(std::span<const std::byte> data);

namespace testing {
/// Whether this CPU runs the SHA-extension code path.
bool sha256_uses_cpu_extensions() noexcept;
/// sha256_hex with the portable code, whatever the CPU.
std::string sha256_portable_hex(std::span<const std::byte> data);
}  // namespace testing

}  // namespace llmaterial::rag::detail
