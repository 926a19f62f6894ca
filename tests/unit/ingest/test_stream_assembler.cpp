// The DCA1000 byte protocols and the stream assembler, in memory: datagrams cut from a known byte
// stream, then lost, reordered, duplicated, corrupted — the frames and the counters must say
// exactly what happened.
#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>
#include <random>

#include "llmaterial/ingest/dca1000.hpp"
#include "llmaterial/ingest/stream_assembler.hpp"

namespace ing = llmaterial::ingest;
namespace dca = llmaterial::ingest::dca1000;

namespace {

std::vector<std::byte> stream_of(std::size_t n) {
  std::vector<std::byte> s(n);
  for (std::size_t i = 0; i < n; ++i) s[i] = static_cast<std::byte>((i * 131 + i / 977) & 0xFF);
  return s;
}

// The datagrams the DCA1000 would send for `stream`: 1456-byte payloads, the last one short.
std::vector<std::vector<std::byte>> datagrams_of(const std::vector<std::byte>& stream) {
  std::vector<std::vector<std::byte>> out;
  std::uint32_t seq = 1;
  for (std::size_t off = 0; off < stream.size(); off += dca::max_payload_bytes, ++seq) {
    const std::size_t n = std::min(dca::max_payload_bytes, stream.size() - off);
    std::vector<std::byte> d(dca::data_header_bytes + n);
    dca::encode_data_header({seq, off}, std::span<std::byte, dca::data_header_bytes>(d.data(), dca::data_header_bytes));
    std::copy_n(stream.begin() + static_cast<std::ptrdiff_t>(off), n, d.begin() + dca::data_header_bytes);
    out.push_back(std::move(d));
  }
  return out;
}

struct collected {
  std::vector<std::uint64_t> numbers;
  std::vector<std::vector<std::byte>> frames;
  std::vector<std::uint64_t> lost;
  ing::frame_sink sink() {
    return [this](const ing::frame_view& f) {
      numbers.push_back(f.number);
      frames.emplace_back(f.bytes.begin(), f.bytes.end());
      lost.push_back(f.lost_bytes);
    };
  }
};

constexpr std::size_t frame_bytes = 10000;  // not a multiple of 1456: datagrams straddle frames

}  // namespace

TEST(Dca1000Protocol, CommandBytesMatchTheDocumentedExamples) {
  const auto gen = dca::encode(dca::fpga_config{});
  const auto cmd = dca::encode_command(dca::command::config_fpga_gen, gen);
  const std::vector<unsigned> want = {0x5A, 0xA5, 0x03, 0x00, 0x06, 0x00, 0x01, 0x02, 0x01, 0x02, 0x03, 0x1E, 0xAA, 0xEE};
  ASSERT_EQ(cmd.size(), want.size());
  for (std::size_t i = 0; i < want.size(); ++i) EXPECT_EQ(std::to_integer<unsigned>(cmd[i]), want[i]) << i;

  const auto pkt = dca::encode_command(dca::command::config_packet_data, dca::encode(dca::packet_config{1470, 25}));
  const std::vector<unsigned> want_pkt = {0x5A, 0xA5, 0x0B, 0x00, 0x06, 0x00, 0xBE, 0x05, 0x35, 0x0C, 0x00, 0x00, 0xAA, 0xEE};
  ASSERT_EQ(pkt.size(), want_pkt.size());
  for (std::size_t i = 0; i < want_pkt.size(); ++i) EXPECT_EQ(std::to_integer<unsigned>(pkt[i]), want_pkt[i]) << i;

  const auto req = dca::decode_command(pkt);
  ASSERT_TRUE(req);
  EXPECT_EQ(req->code, 0x0B);
  EXPECT_NEAR(*dca::decode_packet_delay_us(req->data), 25.0, 1e-9);
}

TEST(Dca1000Protocol, ResponsesRoundTripAndMalformedOnesAreRefused) {
  const auto r = dca::encode_response(0x0E, (9u << 7) | 2u);
  const auto back = dca::decode_response(r);
  ASSERT_TRUE(back);
  EXPECT_EQ(back->code, 0x0E);
  EXPECT_EQ(dca::fpga_version_text(back->status), "2.9");
  auto bad = r;
  bad[7] = std::byte{0};  // footer broken
  EXPECT_FALSE(dca::decode_response(bad));
  EXPECT_FALSE(dca::decode_response(std::span<const std::byte>(r.data(), 7)));
  EXPECT_FALSE(dca::decode_command(std::span<const std::byte>(r.data(), 8)));  // length 0x? mismatch
  EXPECT_EQ(dca::describe_system_error((1u << 0) | (1u << 9)), "no LVDS data, LVDS buffer full");
  EXPECT_EQ(dca::name(0x05), "RECORD_START");
  EXPECT_EQ(dca::name(0x0C), "0x0C");
}

TEST(Dca1000Protocol, DataHeaderIsLittleEndianU32AndU48) {
  std::array<std::byte, dca::data_header_bytes> h{};
  dca::encode_data_header({0x01020304u, 0x0000A0B0C0D0E0F0ull}, h);
  EXPECT_EQ(std::to_integer<unsigned>(h[0]), 0x04u);
  EXPECT_EQ(std::to_integer<unsigned>(h[3]), 0x01u);
  EXPECT_EQ(std::to_integer<unsigned>(h[4]), 0xF0u);
  EXPECT_EQ(std::to_integer<unsigned>(h[9]), 0xA0u);
  const auto d = dca::decode_data_header(h);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->seq, 0x01020304u);
  EXPECT_EQ(d->byte_count, 0xA0B0C0D0E0F0ull);
}

TEST(StreamAssembler, InOrderStreamGivesEveryFrameByteExactWithNoLoss) {
  const auto s = stream_of(frame_bytes * 5);
  ing::stream_assembler a({frame_bytes, 4, 8});
  collected c;
  for (const auto& d : datagrams_of(s)) a.push(d, c.sink());
  // Every frame is complete: all five go out before the end of the stream is declared.
  ASSERT_EQ(c.frames.size(), 5u);
  for (std::size_t f = 0; f < 5; ++f) {
    EXPECT_EQ(c.numbers[f], f);
    EXPECT_EQ(c.lost[f], 0u);
    EXPECT_TRUE(std::equal(c.frames[f].begin(), c.frames[f].end(), s.begin() + static_cast<std::ptrdiff_t>(f * frame_bytes)));
  }
  a.finish(c.sink());
  const auto& k = a.counters();
  EXPECT_EQ(k.packets, (s.size() + 1455) / 1456);
  EXPECT_EQ(k.bytes, s.size());
  EXPECT_EQ(k.lost_packets, 0u);
  EXPECT_EQ(k.lost_bytes, 0u);
  EXPECT_EQ(k.frames, 5u);
  EXPECT_EQ(k.frames_with_loss, 0u);
  EXPECT_EQ(k.out_of_order + k.duplicates + k.invalid + k.late, 0u);
}

TEST(StreamAssembler, LostDatagramIsZeroFilledCountedAndFlagsOnlyTheFramesItTouches) {
  const auto s = stream_of(frame_bytes * 6);
  auto ds = datagrams_of(s);
  // Datagram 7 (0-based 6) covers stream bytes [8736, 10192): the end of frame 0 and the start of frame 1.
  ds.erase(ds.begin() + 6);
  ing::stream_assembler a({frame_bytes, 4, 4});
  collected c;
  for (const auto& d : ds) a.push(d, c.sink());
  a.finish(c.sink());
  ASSERT_EQ(c.frames.size(), 6u);
  EXPECT_EQ(c.lost[0], 10000u - 8736u);
  EXPECT_EQ(c.lost[1], 10192u - 10000u);
  for (std::size_t f = 2; f < 6; ++f) EXPECT_EQ(c.lost[f], 0u) << f;
  for (std::size_t i = 8736; i < 10000; ++i) ASSERT_EQ(c.frames[0][i], std::byte{0}) << i;
  EXPECT_TRUE(std::equal(c.frames[0].begin(), c.frames[0].begin() + 8736, s.begin()));
  const auto& k = a.counters();
  EXPECT_EQ(k.lost_packets, 1u);
  EXPECT_EQ(k.lost_bytes, 1456u);
  EXPECT_EQ(k.frames_with_loss, 2u);
  EXPECT_EQ(k.frames, 6u);
}

TEST(StreamAssembler, ReorderedAndDuplicatedDatagramsAreCountedAndLoseNothing) {
  const auto s = stream_of(frame_bytes * 8);
  auto ds = datagrams_of(s);
  std::mt19937 rng(7);
  // Swap neighbours (each swapped pair gives one datagram that arrives after a higher sequence)
  // and repeat a few datagrams.
  std::size_t swaps = 0;
  for (std::size_t i = 1; i + 1 < ds.size(); i += 5, ++swaps) std::swap(ds[i], ds[i + 1]);
  const std::vector<std::byte> dup_a = ds[3], dup_b = ds[20];
  ds.insert(ds.begin() + 10, dup_a);
  ds.insert(ds.begin() + 30, dup_b);
  ing::stream_assembler a({frame_bytes, 4, 8});
  collected c;
  for (const auto& d : ds) a.push(d, c.sink());
  a.finish(c.sink());
  ASSERT_EQ(c.frames.size(), 8u);
  for (std::size_t f = 0; f < 8; ++f) {
    EXPECT_EQ(c.lost[f], 0u) << f;
    EXPECT_TRUE(std::equal(c.frames[f].begin(), c.frames[f].end(), s.begin() + static_cast<std::ptrdiff_t>(f * frame_bytes))) << f;
  }
  const auto& k = a.counters();
  EXPECT_EQ(k.duplicates, 2u);
  EXPECT_EQ(k.out_of_order, swaps);
  EXPECT_EQ(k.lost_packets, 0u);
  EXPECT_EQ(k.lost_bytes, 0u);
  EXPECT_EQ(k.packets, datagrams_of(s).size());
}

TEST(StreamAssembler, GarbageAndInconsistentDatagramsAreRefusedWithoutTouchingFrames) {
  const auto s = stream_of(frame_bytes * 3);
  const auto ds = datagrams_of(s);
  ing::stream_assembler a({frame_bytes, 4, 8});
  collected c;
  std::vector<std::byte> shortd(5, std::byte{1});
  auto inconsistent = ds[2];
  inconsistent[4] = std::byte{0x77};  // byte count no longer (seq − 1) · 1456
  std::vector<std::byte> oversized(dca::data_header_bytes + 1500, std::byte{0});
  dca::encode_data_header({1, 0}, std::span<std::byte, dca::data_header_bytes>(oversized.data(), dca::data_header_bytes));
  a.push(shortd, c.sink());
  a.push(oversized, c.sink());
  for (std::size_t i = 0; i < ds.size(); ++i) {
    a.push(ds[i], c.sink());
    if (i == 2) a.push(inconsistent, c.sink());
  }
  a.finish(c.sink());
  EXPECT_EQ(a.counters().invalid, 3u);
  ASSERT_EQ(c.frames.size(), 3u);
  for (std::size_t f = 0; f < 3; ++f)
    EXPECT_TRUE(std::equal(c.frames[f].begin(), c.frames[f].end(), s.begin() + static_cast<std::ptrdiff_t>(f * frame_bytes)));
  EXPECT_EQ(a.counters().lost_bytes, 0u);
}

TEST(StreamAssembler, MissingShortFinalPacketCountsAsLostOnlyAtTheEnd) {
  const auto s = stream_of(frame_bytes * 2);
  auto ds = datagrams_of(s);
  const std::size_t last = ds.back().size() - dca::data_header_bytes;
  ds.pop_back();
  ing::stream_assembler a({frame_bytes, 4, 8});
  collected c;
  for (const auto& d : ds) a.push(d, c.sink());
  EXPECT_EQ(a.counters().lost_bytes, 0u);  // nothing is missing below the highest byte yet
  EXPECT_EQ(c.frames.size(), 1u);
  a.finish(c.sink());
  ASSERT_EQ(c.frames.size(), 2u);
  EXPECT_EQ(c.lost[1], last);
  EXPECT_EQ(a.counters().lost_bytes, last);
  EXPECT_EQ(a.counters().lost_packets, 1u);
  EXPECT_EQ(a.counters().frames_with_loss, 1u);
}

TEST(StreamAssembler, RestartedSequenceStartsANewStreamAndFrameNumbersContinue) {
  // Frames must be big enough that the first stream runs past half the sequence window.
  const std::size_t fb = 1456 * 4000;
  const auto s = stream_of(fb * 9);
  const auto ds = datagrams_of(s);
  ing::stream_assembler a({fb, 2, 8});
  std::vector<std::uint64_t> numbers;
  ing::frame_sink sink = [&](const ing::frame_view& f) { numbers.push_back(f.number); };
  for (const auto& d : ds) a.push(d, sink);
  const auto s2 = stream_of(fb * 2);
  for (const auto& d : datagrams_of(s2)) a.push(d, sink);
  a.finish(sink);
  EXPECT_EQ(a.counters().restarts, 1u);
  ASSERT_EQ(numbers.size(), 11u);
  for (std::size_t i = 0; i < numbers.size(); ++i) EXPECT_EQ(numbers[i], i);
  EXPECT_EQ(a.counters().lost_bytes, 0u);
  EXPECT_EQ(a.counters().duplicates, 0u);
}

TEST(StreamAssembler, HugeJumpCostsNoMemoryAndCountsTheSkippedFrames) {
  const auto s = stream_of(frame_bytes * 2);
  auto ds = datagrams_of(s);
  ing::stream_assembler a({frame_bytes, 4, 8});
  collected c;
  a.push(ds[0], c.sink());
  // A consistent datagram a million frames on (a hostile or broken sender).
  const std::uint32_t far_seq = 7'000'000;
  std::vector<std::byte> far(dca::data_header_bytes + 1456, std::byte{5});
  dca::encode_data_header({far_seq, std::uint64_t{far_seq - 1} * 1456},
                          std::span<std::byte, dca::data_header_bytes>(far.data(), dca::data_header_bytes));
  a.push(far, c.sink());
  a.finish(c.sink());
  const auto& k = a.counters();
  const std::uint64_t last_frame = (std::uint64_t{far_seq - 1} * 1456 + 1456 - 1) / frame_bytes;
  EXPECT_EQ(k.frames, last_frame + 1);
  EXPECT_EQ(k.frames_with_loss, last_frame + 1);
  EXPECT_LE(c.frames.size(), 6u);  // only frames that held data are handed on
  const std::uint64_t end = std::uint64_t{far_seq} * 1456;
  const std::uint64_t tail = (last_frame + 1) * frame_bytes - end;
  EXPECT_EQ(k.lost_packets, far_seq - 2u + (tail + 1455) / 1456);
  EXPECT_EQ(k.lost_bytes, std::uint64_t{far_seq - 2} * 1456 + tail);
}

TEST(StreamAssembler, JoiningARunningStreamStartsAtTheFirstWholeFrame) {
  const auto s = stream_of(frame_bytes * 40);
  const auto ds = datagrams_of(s);
  ing::stream_assembler a({frame_bytes, 4, 8});
  collected c;
  for (std::size_t i = 100; i < ds.size(); ++i) a.push(ds[i], c.sink());
  a.finish(c.sink());
  const std::uint64_t first = (100 * 1456 + frame_bytes - 1) / frame_bytes;
  ASSERT_FALSE(c.numbers.empty());
  EXPECT_EQ(c.numbers.front(), first);
  EXPECT_EQ(c.numbers.back(), 39u);
  EXPECT_EQ(a.counters().lost_packets, 0u);
  for (auto l : c.lost) EXPECT_EQ(l, 0u);
}
