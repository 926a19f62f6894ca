// The DCA1000 control and data ports over real loopback UDP sockets, against the emulator: the
// emulated DCA1000 on 127.0.0.2, the host on 127.0.0.1 (all of 127/8 is local on Linux).
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <mutex>
#include <thread>

#include "llmaterial/ingest/dca1000_emulator.hpp"
#include "llmaterial/ingest/dca1000_link.hpp"
#include "llmaterial/ingest/live_source.hpp"

namespace ing = llmaterial::ingest;
using namespace std::chrono_literals;

namespace {

// A free UDP port on 127.0.0.1 (bound, read back, released: the race with other processes is
// harmless for a test that then binds it at once).
std::uint16_t free_port() {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

ing::dca1000_address loopback() {
  ing::dca1000_address a;
  a.dca_ip = "127.0.0.2";
  a.host_ip = "127.0.0.1";
  a.config_port = free_port();
  a.data_port = free_port();
  while (a.data_port == a.config_port) a.data_port = free_port();
  return a;
}

std::vector<std::byte> pattern(std::size_t n, unsigned salt = 0) {
  std::vector<std::byte> s(n);
  for (std::size_t i = 0; i < n; ++i) s[i] = static_cast<std::byte>((i * 7 + i / 1456 + salt) & 0xFF);
  return s;
}

// Frames collected from a source's thread.
struct frames_seen {
  std::mutex mu;
  std::vector<std::uint64_t> numbers;
  std::vector<std::vector<std::byte>> bytes;
  std::vector<std::uint64_t> lost;
  ing::frame_callback callback() {
    return [this](const ing::source_frame& f) {
      std::lock_guard lk(mu);
      numbers.push_back(f.number);
      bytes.emplace_back(f.bytes.begin(), f.bytes.end());
      lost.push_back(f.lost_bytes);
    };
  }
  std::size_t count() {
    std::lock_guard lk(mu);
    return numbers.size();
  }
};

template <class Pred>
bool wait_for(Pred p, std::chrono::milliseconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (p()) return true;
    std::this_thread::sleep_for(5ms);
  }
  return p();
}

constexpr std::size_t kFrame = 1456 * 5 + 344;  // 7624 bytes: datagrams straddle frames

}  // namespace

TEST(Dca1000Link, ControlSequenceAgainstTheEmulator) {
  const auto addr = loopback();
  ing::dca1000_emulator_options eo;
  eo.address = addr;
  auto emu = ing::dca1000_emulator::start(eo);
  ASSERT_TRUE(emu) << emu.error().text();
  auto ctl = ing::dca1000_control::open(addr, {200ms, 3});
  ASSERT_TRUE(ctl) << ctl.error().text();
  auto v = ctl->connect();
  ASSERT_TRUE(v) << v.error().text();
  EXPECT_EQ(*v, "2.9");
  ASSERT_TRUE(ctl->configure({}, {}));
  ASSERT_TRUE(ctl->record_start());
  EXPECT_TRUE((*emu)->stats().recording);
  ASSERT_TRUE(ctl->record_stop());
  EXPECT_FALSE((*emu)->stats().recording);
  // RECORD_STOP is followed by the asynchronous "record completed" record.
  const auto errs = ctl->system_errors(300ms);
  ASSERT_EQ(errs.size(), 1u);
  EXPECT_EQ(errs[0], ing::dca1000::system_error_record_completed);
  EXPECT_EQ((*emu)->stats().commands, 6u);
}

TEST(Dca1000Link, SilentDca1000GivesAnActionableErrorAfterTheRetries) {
  const auto addr = loopback();
  ing::dca1000_emulator_options eo;
  eo.address = addr;
  auto emu = ing::dca1000_emulator::start(eo);
  ASSERT_TRUE(emu);
  (*emu)->set_silent(true);
  auto ctl = ing::dca1000_control::open(addr, {100ms, 3});
  ASSERT_TRUE(ctl);
  const auto t0 = std::chrono::steady_clock::now();
  auto v = ctl->connect();
  const auto took = std::chrono::steady_clock::now() - t0;
  ASSERT_FALSE(v);
  EXPECT_EQ(v.error().kind, llmaterial::pipeline::error_kind::device);
  const std::string want = "no answer from the DCA1000 at 127.0.0.2:" + std::to_string(addr.config_port) +
                           " to SYSTEM_CONNECT after 3 tries";
  EXPECT_NE(v.error().message.find(want), std::string::npos) << v.error().message;
  EXPECT_NE(v.error().message.find("does this host own 127.0.0.1"), std::string::npos) << v.error().message;
  EXPECT_GE(took, 300ms);
  EXPECT_LT(took, 1500ms);
  // An asynchronous SYSTEM_ERROR interleaved with an answer is kept, not taken for the answer.
  (*emu)->set_silent(false);
  (*emu)->send_system_error(1u << 9);
  auto again = ctl->connect();
  ASSERT_TRUE(again) << again.error().text();
  const auto errs = ctl->system_errors();
  ASSERT_EQ(errs.size(), 1u);
  EXPECT_EQ(ing::dca1000::describe_system_error(errs[0]), "LVDS buffer full");
}

TEST(Dca1000Link, HostAddressThatIsNotOursSaysSo) {
  ing::dca1000_address addr = loopback();
  addr.host_ip = "192.0.2.77";  // TEST-NET-1: never an address of this host
  auto ctl = ing::dca1000_control::open(addr);
  ASSERT_FALSE(ctl);
  EXPECT_EQ(ctl.error().kind, llmaterial::pipeline::error_kind::device);
  EXPECT_NE(ctl.error().message.find("does this host own 192.0.2.77?"), std::string::npos) << ctl.error().message;
}

TEST(Dca1000Source, StreamsFramesByteExactThroughTheWholeLivePath) {
  const auto addr = loopback();
  const auto stream = pattern(kFrame * 6);
  ing::dca1000_emulator_options eo;
  eo.address = addr;
  eo.stream = stream;
  eo.frame_bytes = kFrame;
  eo.frame_period_s = 0.005;
  auto emu = ing::dca1000_emulator::start(eo);
  ASSERT_TRUE(emu);
  ing::dca1000_source_options so;
  so.address = addr;
  so.frame_bytes = kFrame;
  so.control = {200ms, 3};
  so.stop_grace = 300ms;
  frames_seen seen;
  std::atomic<bool> started{false}, stopped{false};
  so.radar.start = [&]() -> llmaterial::pipeline::result<void> {
    started = true;
    return {};
  };
  so.radar.stop = [&]() -> llmaterial::pipeline::result<void> {
    stopped = true;
    return {};
  };
  auto src = ing::start_dca1000_source(so, seen.callback());
  ASSERT_TRUE(wait_for([&] { return seen.count() >= 14; }, 3000ms)) << src->status().error;
  EXPECT_TRUE(started);
  EXPECT_EQ(src->status().state, ing::source_state::streaming);
  EXPECT_EQ(src->status().fpga_version, "2.9");
  src->stop();
  src->join();
  EXPECT_TRUE(stopped);
  const auto st = src->status();
  EXPECT_EQ(st.state, ing::source_state::stopped) << st.error;
  std::lock_guard lk(seen.mu);
  for (std::size_t i = 0; i < seen.numbers.size(); ++i) {
    EXPECT_EQ(seen.numbers[i], i);
    EXPECT_EQ(seen.lost[i], 0u) << i;
    // The emulator loops its 6-frame capture: frame i holds capture frame i mod 6.
    EXPECT_TRUE(std::equal(seen.bytes[i].begin(), seen.bytes[i].end(),
                           stream.begin() + static_cast<std::ptrdiff_t>((i % 6) * kFrame))) << i;
  }
  EXPECT_EQ(st.counters.lost_packets, 0u);
  EXPECT_EQ(st.counters.frames, seen.numbers.size());
  EXPECT_EQ(st.counters.frames_with_loss, 0u);
  EXPECT_EQ(st.counters.bytes, (*emu)->stats().payload_bytes);
  EXPECT_GT(st.fps, 0.0);
}

TEST(Dca1000Source, LossReorderingAndDuplicatesAreCountedExactly) {
  const auto addr = loopback();
  const auto stream = pattern(kFrame * 4, 3);
  ing::dca1000_emulator_options eo;
  eo.address = addr;
  eo.stream = stream;
  eo.frame_bytes = kFrame;
  eo.frame_period_s = 0.003;
  eo.loss = 0.03;
  eo.loss_burst = 2;
  eo.reorder = 0.05;
  eo.duplicate = 0.05;
  eo.seed = 11;
  auto emu = ing::dca1000_emulator::start(eo);
  ASSERT_TRUE(emu);
  ing::dca1000_source_options so;
  so.address = addr;
  so.frame_bytes = kFrame;
  so.control = {200ms, 3};
  so.stop_grace = 300ms;
  frames_seen seen;
  auto src = ing::start_dca1000_source(so, seen.callback());
  ASSERT_TRUE(wait_for([&] { return seen.count() >= 60; }, 5000ms)) << src->status().error;
  src->stop();
  src->join();
  const auto st = src->status();
  const auto es = (*emu)->stats();
  ASSERT_GT(es.dropped, 0u);
  // Every datagram the emulator left out is a lost packet; nothing else is.
  EXPECT_EQ(st.counters.lost_packets, es.dropped);
  EXPECT_GT(st.counters.duplicates, 0u);
  EXPECT_GT(st.counters.out_of_order, 0u);
  EXPECT_GT(st.counters.frames_with_loss, 0u);
  EXPECT_EQ(st.counters.kernel_drops, 0u);
  std::uint64_t lost_in_frames = 0;
  std::lock_guard lk(seen.mu);
  for (std::size_t i = 0; i < seen.numbers.size(); ++i) {
    lost_in_frames += seen.lost[i];
    // Where nothing was lost the frame is the capture's, byte for byte.
    if (seen.lost[i] == 0) {
      EXPECT_TRUE(std::equal(seen.bytes[i].begin(), seen.bytes[i].end(),
                             stream.begin() + static_cast<std::ptrdiff_t>((seen.numbers[i] % 4) * kFrame))) << i;
    }
  }
  EXPECT_EQ(lost_in_frames, st.counters.lost_bytes);
}

TEST(Dca1000Source, ForeignAndGarbageDatagramsAreRefusedAndCounted) {
  const auto addr = loopback();
  ing::dca1000_emulator_options eo;
  eo.address = addr;
  eo.stream = pattern(kFrame * 2);
  eo.frame_bytes = kFrame;
  eo.frame_period_s = 0.01;
  auto emu = ing::dca1000_emulator::start(eo);
  ASSERT_TRUE(emu);
  ing::dca1000_source_options so;
  so.address = addr;
  so.frame_bytes = kFrame;
  so.control = {200ms, 3};
  so.stop_grace = 200ms;
  frames_seen seen;
  auto src = ing::start_dca1000_source(so, seen.callback());
  ASSERT_TRUE(wait_for([&] { return seen.count() >= 3; }, 3000ms)) << src->status().error;
  // From another host: refused whatever it holds. From the DCA1000's address: checked and refused.
  auto send_from = [&](const char* ip, const std::vector<std::byte>& d) {
    const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in me{};
    me.sin_family = AF_INET;
    inet_pton(AF_INET, ip, &me.sin_addr);
    ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&me), sizeof me), 0);
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(addr.data_port);
    inet_pton(AF_INET, "127.0.0.1", &to.sin_addr);
    ::sendto(fd, d.data(), d.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
    ::close(fd);
  };
  std::vector<std::byte> forged(1466, std::byte{0});
  ing::dca1000::encode_data_header({1, 0}, std::span<std::byte, 10>(forged.data(), 10));
  for (int i = 0; i < 5; ++i) send_from("127.0.0.3", forged);
  for (int i = 0; i < 4; ++i) send_from("127.0.0.2", std::vector<std::byte>(7, std::byte{0x42}));
  ASSERT_TRUE(wait_for([&] { return src->status().counters.foreign >= 5 && src->status().counters.invalid >= 4; }, 2000ms));
  const std::size_t before = seen.count();
  ASSERT_TRUE(wait_for([&] { return seen.count() >= before + 3; }, 3000ms));
  src->stop();
  src->join();
  const auto st = src->status();
  EXPECT_EQ(st.counters.foreign, 5u);
  EXPECT_EQ(st.counters.invalid, 4u);
  EXPECT_EQ(st.counters.lost_packets, 0u);
  EXPECT_EQ(st.counters.duplicates, 0u);
  EXPECT_EQ(st.state, ing::source_state::stopped);
}

TEST(Dca1000Source, RestartedDca1000IsFollowedAndFrameNumbersKeepGrowing) {
  const auto addr = loopback();
  ing::dca1000_emulator_options eo;
  eo.address = addr;
  eo.stream = pattern(kFrame * 3);
  eo.frame_bytes = kFrame;
  eo.frame_period_s = 0.002;
  auto emu = ing::dca1000_emulator::start(eo);
  ASSERT_TRUE(emu);
  ing::dca1000_source_options so;
  so.address = addr;
  so.frame_bytes = kFrame;
  so.control = {200ms, 3};
  so.stop_grace = 200ms;
  frames_seen seen;
  auto src = ing::start_dca1000_source(so, seen.callback());
  ASSERT_TRUE(wait_for([&] { return seen.count() >= 60; }, 3000ms)) << src->status().error;
  (*emu)->restart_sequence();
  ASSERT_TRUE(wait_for([&] { return src->status().counters.restarts >= 1; }, 2000ms));
  const std::size_t at_restart = seen.count();
  ASSERT_TRUE(wait_for([&] { return seen.count() >= at_restart + 10; }, 3000ms));
  src->stop();
  src->join();
  std::lock_guard lk(seen.mu);
  for (std::size_t i = 1; i < seen.numbers.size(); ++i) ASSERT_GT(seen.numbers[i], seen.numbers[i - 1]) << i;
  EXPECT_EQ(src->status().counters.restarts, 1u);
}

TEST(Dca1000Source, UnansweredConfigurationEndsInErrorNotAHang) {
  const auto addr = loopback();
  ing::dca1000_emulator_options eo;
  eo.address = addr;
  auto emu = ing::dca1000_emulator::start(eo);
  ASSERT_TRUE(emu);
  (*emu)->set_silent(true);
  ing::dca1000_source_options so;
  so.address = addr;
  so.frame_bytes = kFrame;
  so.control = {50ms, 2};
  frames_seen seen;
  auto src = ing::start_dca1000_source(so, seen.callback());
  ASSERT_TRUE(wait_for([&] { return src->status().state == ing::source_state::error; }, 2000ms));
  EXPECT_NE(src->status().error.find("no answer from the DCA1000"), std::string::npos) << src->status().error;
  src->stop();
  src->join();
}
