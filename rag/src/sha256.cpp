#include "llmaterial/rag/sha256.hpp"

#include <immintrin.h>

#include <algorithm>
#include <cstring>

namespace llmaterial::rag::detail {
namespace {

constexpr std::uint32_t k_round[64] = {
    0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5,
    0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174,
    0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
    0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967,
    0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85,
    0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
    0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
    0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2};

constexpr std::uint32_t rotr(std::uint32_t x, int n) noexcept { return (x >> n) | (x << (32 - n)); }

// FIPS 180-4 §6.2.2, one 64-byte block at a time.
void blocks_portable(std::uint32_t* h_, const std::uint8_t* p, std::size_t n) noexcept {
  for (; n > 0; --n, p += 64) {
    std::uint32_t w[64];
    for (int i = 0; i < 16; ++i)
      w[i] = (std::uint32_t(p[4 * i]) << 24) | (std::uint32_t(p[4 * i + 1]) << 16) |
             (std::uint32_t(p[4 * i + 2]) << 8) | std::uint32_t(p[4 * i + 3]);
    for (int i = 16; i < 64; ++i) {
      const std::uint32_t s0 = rotr(w[i - 15], 7) ^ rotr(w[i - 15], 18) ^ (w[i - 15] >> 3);
      const std::uint32_t s1 = rotr(w[i - 2], 17) ^ rotr(w[i - 2], 19) ^ (w[i - 2] >> 10);
      w[i] = w[i - 16] + s0 + w[i - 7] + s1;
    }
    std::uint32_t a = h_[0], b = h_[1], c = h_[2], d = h_[3], e = h_[4], f = h_[5], g = h_[6], h = h_[7];
    for (int i = 0; i < 64; ++i) {
      const std::uint32_t s1 = rotr(e, 6) ^ rotr(e, 11) ^ rotr(e, 25);
      const std::uint32_t ch = (e & f) ^ (~e & g);
      const std::uint32_t t1 = h + s1 + ch + k_round[i] + w[i];
      const std::uint32_t s0 = rotr(a, 2) ^ rotr(a, 13) ^ rotr(a, 22);
      const std::uint32_t maj = (a & b) ^ (a & c) ^ (b & c);
      const std::uint32_t t2 = s0 + maj;
      h = g; g = f; f = e; e = d + t1; d = c; c = b; b = a; a = t1 + t2;
    }
    h_[0] += a; h_[1] += b; h_[2] += c; h_[3] += d; h_[4] += e; h_[5] += f; h_[6] += g; h_[7] += h;
  }
}

// The same compression with the x86 SHA extensions (Intel SHA-NI: sha256rnds2 does two rounds,
// sha256msg1/msg2 the message schedule): the 6 MiB of a demo upload's inputs hash in 4.4 ms
// instead of ~28 (measured on this project's 2-core machine; docs/performance.md). The state is kept as ABEF/CDGH, the layout sha256rnds2 works on.
__attribute__((target("sha,sse4.1,ssse3"))) void blocks_shani(std::uint32_t* state, const std::uint8_t* p,
                                                              std::size_t n) noexcept {
  const __m128i byte_swap = _mm_set_epi64x(0x0c0d0e0f08090a0bLL, 0x0405060700010203LL);
  __m128i tmp = _mm_shuffle_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(state)), 0xB1);    // CDAB
  __m128i st1 = _mm_shuffle_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(state + 4)), 0x1B);  // EFGH
  __m128i st0 = _mm_alignr_epi8(tmp, st1, 8);  // ABEF
  st1 = _mm_blend_epi16(st1, tmp, 0xF0);       // CDGH
  for (; n > 0; --n, p += 64) {
    const __m128i abef = st0, cdgh = st1;
    __m128i w[4];  // the last four groups of four schedule words, w[g % 4] = W[4g .. 4g+3]
    for (int g = 0; g < 16; ++g) {
      __m128i& cur = w[g & 3];
      if (g < 4) {
        cur = _mm_shuffle_epi8(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p + 16 * g)), byte_swap);
      } else {
        // W[i] = σ1(W[i−2]) + W[i−7] + σ0(W[i−15]) + W[i−16], four at a time.
        const __m128i prev = w[(g - 1) & 3], prev2 = w[(g - 2) & 3];
        cur = _mm_sha256msg1_epu32(cur, w[(g - 3) & 3]);  // cur held W[4(g−4) ..]
        cur = _mm_add_epi32(cur, _mm_alignr_epi8(prev, prev2, 4));
        cur = _mm_sha256msg2_epu32(cur, prev);
      }
      __m128i msg = _mm_add_epi32(cur, _mm_loadu_si128(reinterpret_cast<const __m128i*>(k_round + 4 * g)));
      st1 = _mm_sha256rnds2_epu32(st1, st0, msg);
      msg = _mm_shuffle_epi32(msg, 0x0E);
      st0 = _mm_sha256rnds2_epu32(st0, st1, msg);
    }
    st0 = _mm_add_epi32(st0, abef);
    st1 = _mm_add_epi32(st1, cdgh);
  }
  tmp = _mm_shuffle_epi32(st0, 0x1B);      // FEBA
  st1 = _mm_shuffle_epi32(st1, 0xB1);      // DCHG
  st0 = _mm_blend_epi16(tmp, st1, 0xF0);   // DCBA
  st1 = _mm_alignr_epi8(st1, tmp, 8);      // HGFE
  _mm_storeu_si128(reinterpret_cast<__m128i*>(state), st0);
  _mm_storeu_si128(reinterpret_cast<__m128i*>(state + 4), st1);
}

using blocks_fn = void (*)(std::uint32_t*, const std::uint8_t*, std::size_t) noexcept;

blocks_fn pick_blocks() noexcept {
  __builtin_cpu_init();
  return __builtin_cpu_supports("sha") && __builtin_cpu_supports("sse4.1") ? blocks_shani : blocks_portable;
}

const blocks_fn k_blocks = pick_blocks();

}  // namespace

namespace {
std::string hex_of(sha256 s, std::span<const std::byte> data) {
  s.update(data);
  const auto digest = s.finish();
  static constexpr char hex[] = "0123456789abcdef";
  std::string out(64, '0');
  for (int i = 0; i < 32; ++i) {
    out[2 * i] = hex[digest[i] >> 4];
    out[2 * i + 1] = hex[digest[i] & 15];
  }
  return out;
}
}  // namespace

namespace testing {
bool sha256_uses_cpu_extensions() noexcept { return k_blocks == blocks_shani; }
std::string sha256_portable_hex(std::span<const std::byte> data) { return hex_of(sha256(sha256::portable_tag{}), data); }
}  // namespace testing

sha256::sha256() noexcept
    : h_{0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19} {}

sha256::sha256(portable_tag) noexcept : sha256() { portable_ = true; }

void sha256::blocks(const std::uint8_t* p, std::size_t n) noexcept {
  (portable_ ? blocks_portable : k_blocks)(h_.data(), p, n);
}

void sha256::update(std::span<const std::byte> data) noexcept {
  const auto* p = reinterpret_cast<const std::uint8_t*>(data.data());
  std::size_t n = data.size();
  total_bytes_ += n;
  if (buffered_ > 0) {
    const std::size_t take = std::min(n, 64 - buffered_);
    std::memcpy(buf_.data() + buffered_, p, take);
    buffered_ += take; p += take; n -= take;
    if (buffered_ < 64) return;
    blocks(buf_.data(), 1);
    buffered_ = 0;
  }
  if (n >= 64) {
    blocks(p, n / 64);
    p += n / 64 * 64;
    n %= 64;
  }
  if (n > 0) { std::memcpy(buf_.data(), p, n); buffered_ = n; }
}

std::array<std::uint8_t, 32> sha256::finish() noexcept {
  const std::uint64_t bits = total_bytes_ * 8;
  buf_[buffered_++] = 0x80;
  if (buffered_ > 56) {
    std::memset(buf_.data() + buffered_, 0, 64 - buffered_);
    blocks(buf_.data(), 1);
    buffered_ = 0;
  }
  std::memset(buf_.data() + buffered_, 0, 56 - buffered_);
  for (int i = 0; i < 8; ++i) buf_[56 + i] = std::uint8_t(bits >> (56 - 8 * i));
  blocks(buf_.data(), 1);
  std::array<std::uint8_t, 32> out{};
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 4; ++j) out[4 * i + j] = std::uint8_t(h_[i] >> (24 - 8 * j));
  return out;
}

std::string sha256_hex(std::span<const std::byte> data) { return hex_of(sha256(), data); }

}  // namespace llmaterial::rag::detail
