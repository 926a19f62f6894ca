// Seeded mutation fuzzing of the live path's parsers (a start on issue 11's fuzz targets): the
// DCA1000 byte codecs, the stream assembler and the radar CLI reply parser are fed valid inputs
// mutated at random — flipped bytes, cut lengths, forged sequence numbers and byte counts — and
// must keep their invariants: no crash, frames of exactly the frame size in increasing order, a
// loss never larger than the frame, and every datagram accounted for. Seeds are fixed, so a
// failure reproduces; each target is bounded to a fixed number of inputs (well under a second).
#include <gtest/gtest.h>

#include <random>

#include "llmaterial/ingest/dca1000.hpp"
#include "llmaterial/ingest/radar_cli.hpp"
#include "llmaterial/ingest/stream_assembler.hpp"

namespace ing = llmaterial::ingest;
namespace dca = llmaterial::ingest::dca1000;

namespace {

std::vector<std::byte> valid_datagram(std::uint32_t seq, std::size_t payload, std::mt19937& rng) {
  std::vector<std::byte> d(dca::data_header_bytes + payload);
  dca::encode_data_header({seq, std::uint64_t{seq - 1} * dca::max_payload_bytes},
                          std::span<std::byte, dca::data_header_bytes>(d.data(), dca::data_header_bytes));
  for (std::size_t i = dca::data_header_bytes; i < d.size(); ++i) d[i] = static_cast<std::byte>(rng());
  return d;
}

void mutate(std::vector<std::byte>& d, std::mt19937& rng) {
  std::uniform_int_distribution<int> what(0, 5);
  switch (what(rng)) {
    case 0:  // flip a few bytes anywhere (header included)
      for (int k = 0; k < 3 && !d.empty(); ++k) d[rng() % d.size()] ^= static_cast<std::byte>(1u << (rng() % 8));
      break;
    case 1:  // cut it short
      d.resize(rng() % (d.size() + 1));
      break;
    case 2:  // grow it past the largest payload
      d.resize(d.size() + 1 + rng() % 600, std::byte{0x5A});
      break;
    case 3: {  // a consistent header with a far sequence number
      const std::uint32_t seq = 1 + rng() % 5'000'000;
      if (d.size() >= dca::data_header_bytes)
        dca::encode_data_header({seq, std::uint64_t{seq - 1} * dca::max_payload_bytes},
                                std::span<std::byte, dca::data_header_bytes>(d.data(), dca::data_header_bytes));
      break;
    }
    case 4: {  // sequence 0, or a byte count of 2^48 − 1
      if (d.size() >= dca::data_header_bytes)
        dca::encode_data_header({static_cast<std::uint32_t>(rng() % 2), (std::uint64_t{1} << 48) - 1},
                                std::span<std::byte, dca::data_header_bytes>(d.data(), dca::data_header_bytes));
      break;
    }
    default:  // left valid
      break;
  }
}

}  // namespace

TEST(IngestFuzz, StreamAssemblerKeepsItsInvariantsUnderMutatedDatagrams) {
  for (std::uint32_t seed = 1; seed <= 3; ++seed) {
    std::mt19937 rng(seed);
    const std::size_t frame_bytes = 1000 + rng() % 20000;
    ing::stream_assembler a({frame_bytes, 1 + rng() % 5, rng() % 100});
    std::uint64_t last = 0, handed = 0;
    bool any = false;
    const ing::frame_sink sink = [&](const ing::frame_view& f) {
      ASSERT_EQ(f.bytes.size(), frame_bytes);
      ASSERT_LE(f.lost_bytes, frame_bytes);
      if (any) ASSERT_GT(f.number, last);
      last = f.number;
      any = true;
      ++handed;
    };
    std::uint32_t seq = 1;
    std::uint64_t pushed = 0;
    for (int i = 0; i < 12000; ++i) {
      auto d = valid_datagram(seq, rng() % 8 == 0 ? rng() % dca::max_payload_bytes : dca::max_payload_bytes, rng);
      seq += 1 + (rng() % 50 == 0 ? rng() % 5 : 0);  // sometimes skip (loss)
      if (rng() % 3 == 0) mutate(d, rng);
      a.push(d, sink);
      ++pushed;
      if (rng() % 5000 == 0) a.finish(sink);
      if (::testing::Test::HasFatalFailure()) return;
    }
    a.finish(sink);
    const auto& c = a.counters();
    // Each datagram is exactly one of packet, duplicate, invalid or stale-late; a packet may also
    // count as late when part of it landed in a frame already handed on.
    EXPECT_LE(c.packets + c.duplicates + c.invalid, pushed) << "seed " << seed;
    EXPECT_GE(c.packets + c.duplicates + c.invalid + c.late, pushed) << "seed " << seed;
    EXPECT_LE(c.frames_with_loss, c.frames) << "seed " << seed;
    EXPECT_LE(handed, c.frames) << "seed " << seed;
    EXPECT_GT(c.invalid, 0u) << "the mutations never produced an invalid datagram: the driver is broken";
  }
}

TEST(IngestFuzz, ProtocolCodecsRefuseOrRoundTripEveryMutation) {
  std::mt19937 rng(99);
  for (int i = 0; i < 50000; ++i) {
    std::vector<std::uint8_t> data(rng() % 12);
    for (auto& b : data) b = static_cast<std::uint8_t>(rng());
    auto cmd = dca::encode_command(static_cast<dca::command>(rng() % 16), data);
    const bool mutated = rng() % 2 == 0;
    if (mutated) mutate(cmd, rng);
    const auto req = dca::decode_command(cmd);
    if (!mutated) {
      ASSERT_TRUE(req);
      ASSERT_EQ(req->data, data);
    }
    if (req) {  // whatever decodes re-encodes to the same bytes
      const auto again = dca::encode_command(static_cast<dca::command>(req->code), req->data);
      ASSERT_EQ(again, cmd);
    }
    auto resp = dca::encode_response(static_cast<std::uint16_t>(rng()), static_cast<std::uint16_t>(rng()));
    std::vector<std::byte> r(resp.begin(), resp.end());
    if (rng() % 2) mutate(r, rng);
    if (const auto back = dca::decode_response(r)) {
      const auto again = dca::encode_response(back->code, back->status);
      ASSERT_TRUE(std::equal(again.begin(), again.end(), r.begin(), r.end()));
    }
    (void)dca::describe_system_error(static_cast<std::uint16_t>(rng()));
    (void)dca::fpga_version_text(static_cast<std::uint16_t>(rng()));
    (void)dca::decode_packet_delay_us(data);
  }
}

TEST(IngestFuzz, CliReplyParserTakesAnyBytesWithoutLosingCount) {
  const std::vector<std::string> pieces = {"profileCfg 0 60 7 6 60 0 0 66 1 256 10000 0 0 158", "\n\r", "\r\n", "\r", "\n",
                                           "Done", "Error -1", "Error: Invalid usage of the CLI command", "Ignored: Sensor is already stopped",
                                           "Skipped", "'frob' is not recognized as a CLI command", "mmwDemo:/>", "mmwDemo:/",
                                           ">", "\x01\xff", std::string(300, 'x'), "*****", " "};
  std::mt19937 rng(7);
  for (int i = 0; i < 20000; ++i) {
    ing::cli_reply_parser p("profileCfg 0 60 7 6 60 0 0 66 1 256 10000 0 0 158");
    std::size_t fed = 0, took = 0;
    const int n = 1 + static_cast<int>(rng() % 12);
    for (int k = 0; k < n && !p.complete(); ++k) {
      std::string chunk = pieces[rng() % pieces.size()];
      if (rng() % 4 == 0 && !chunk.empty()) chunk[rng() % chunk.size()] = static_cast<char>(rng());
      fed += chunk.size();
      took += p.feed(chunk);
    }
    ASSERT_LE(took, fed);
    ASSERT_EQ(p.bytes_seen(), took);
    const auto r = p.reply();  // status none is allowed: radar_cli refuses a prompt without a status line
    ASSERT_LE(r.lines.size(), took + 1);
    ASSERT_LE(p.tail().size(), 1024u);
  }
}
