// SHA-256: FIPS 180-4 test vectors, and the SHA-extension path against the portable one.
#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

#include "llmaterial/rag/sha256.hpp"

using namespace llmaterial::rag::detail;

namespace {
std::span<const std::byte> bytes(const std::string& s) { return {reinterpret_cast<const std::byte*>(s.data()), s.size()}; }
}  // namespace

TEST(Sha256, FipsVectors) {
  EXPECT_EQ(sha256_hex(bytes("")), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex(bytes("abc")), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_hex(bytes("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq")),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(sha256_hex(bytes(std::string(1000000, 'a'))),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  EXPECT_EQ(llmaterial::rag::detail::testing::sha256_portable_hex(bytes("abc")), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(Sha256, FastPathEqualsPortableAtEveryLengthAndSplit) {
  if (!llmaterial::rag::detail::testing::sha256_uses_cpu_extensions()) GTEST_SKIP() << "this CPU has no SHA extensions: only the portable code runs";
  std::mt19937 rng(7);
  std::string data(70000, '\0');
  for (char& c : data) c = char(rng());
  for (std::size_t n = 0; n < 300; ++n) {
    const std::string part = data.substr(0, n);
    ASSERT_EQ(sha256_hex(bytes(part)), llmaterial::rag::detail::testing::sha256_portable_hex(bytes(part))) << "length " << n;
  }
  for (std::size_t n : {1000u, 4096u, 65536u, 70000u})
    ASSERT_EQ(sha256_hex(bytes(data.substr(0, n))), llmaterial::rag::detail::testing::sha256_portable_hex(bytes(data.substr(0, n)))) << n;
  // Updates in uneven pieces give the one-shot hash.
  sha256 s;
  for (std::size_t i = 0; i < data.size();) {
    const std::size_t k = std::min<std::size_t>(data.size() - i, 1 + rng() % 200);
    s.update(bytes(data.substr(i, k)));
    i += k;
  }
  const auto d = s.finish();
  std::string hex;
  for (auto b : d) {
    static constexpr char h[] = "0123456789abcdef";
    hex += h[b >> 4];
    hex += h[b & 15];
  }
  EXPECT_EQ(hex, llmaterial::rag::detail::testing::sha256_portable_hex(bytes(data)));
}
