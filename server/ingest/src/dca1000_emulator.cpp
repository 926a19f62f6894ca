#include "llmaterial/ingest/dca1000_emulator.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <random>
#include <thread>

namespace llmaterial::ingest {

using pipeline::error_kind;
using pipeline::fail;
using clock_type = std::chrono::steady_clock;

namespace {

constexpr std::size_t payload = dca1000::max_payload_bytes;

pipeline::result<sockaddr_in> address_of(const std::string& ip, std::uint16_t port) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  if (inet_pton(AF_INET, ip.c_str(), &a.sin_addr) != 1)
    return fail(error_kind::invalid_argument, "'" + ip + "' is not an IPv4 address");
  return a;
}

pipeline::result<int> bound(const sockaddr_in& a, const std::string& what) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return fail(error_kind::device, std::string("socket: ") + std::strerror(errno));
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  const int big = 8 << 20;
  ::setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &big, sizeof big);
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0) {
    const int e = errno;
    ::close(fd);
    char ip[INET_ADDRSTRLEN];
    inet_ntop(AF_INET, &a.sin_addr, ip, sizeof ip);
    return fail(error_kind::device, "the emulated DCA1000 cannot bind its " + what + " " + ip + ":" +
                                        std::to_string(ntohs(a.sin_port)) + ": " + std::strerror(e));
  }
  return fd;
}

}  // namespace

struct dca1000_emulator::impl {
  dca1000_emulator_options o;
  int control_fd = -1, data_fd = -1;
  sockaddr_in host_control{}, host_data{};
  std::thread control_thread, stream_thread;
  std::atomic<bool> stopping{false}, silent{false}, sensor_on{false}, restart{false};
  mutable std::mutex mu;
  std::condition_variable cv;
  bool recording = false;
  bool flush_final = false;  // RECORD_STOP: send what is left of the last packet
  dca1000_emulator_stats stats;
  double packet_delay_us = 25;

  ~impl() {
    if (control_fd >= 0) ::close(control_fd);
    if (data_fd >= 0) ::close(data_fd);
  }

  void answer(std::uint16_t code, std::uint16_t status) {
    const auto r = dca1000::encode_response(code, status);
    ::sendto(control_fd, r.data(), r.size(), 0, reinterpret_cast<const sockaddr*>(&host_control), sizeof host_control);
  }

  void control_loop() {
    std::byte buf[1024];
    while (!stopping) {
      pollfd p{control_fd, POLLIN, 0};
      if (::poll(&p, 1, 50) <= 0) continue;
      const ssize_t n = ::recv(control_fd, buf, sizeof buf, MSG_DONTWAIT);
      if (n <= 0 || silent) continue;
      const auto req = dca1000::decode_command(std::span<const std::byte>(buf, static_cast<std::size_t>(n)));
      if (!req) continue;  // the FPGA ignores what it cannot parse
      std::uint16_t status = 0;
      bool stopped = false;
      {
        std::lock_guard lk(mu);
        ++stats.commands;
        switch (req->code) {
          case 0x01: case 0x02: case 0x03: case 0x09: break;
          case 0x0B:
            if (auto d = dca1000::decode_packet_delay_us(req->data)) packet_delay_us = *d;
            else status = 1;
            break;
          case 0x0E: status = o.fpga_version; break;
          case 0x05:
            recording = true;
            restart = true;  // every RECORD_START begins at sequence 1, byte 0
            break;
          case 0x06:
            stopped = recording;
            recording = false;
            flush_final = true;
            break;
          default: status = 1; break;
        }
        stats.recording = recording;
      }
      cv.notify_all();
      answer(req->code, status);
      if (stopped) answer(static_cast<std::uint16_t>(dca1000::command::system_error), dca1000::system_error_record_completed);
    }
  }

  // Sends `batch` datagrams in one sendmmsg (loopback never blocks: a full receiver drops).
  void send_batch(std::vector<std::vector<std::byte>>& batch) {
    if (batch.empty()) return;
    std::vector<mmsghdr> msgs(batch.size());
    std::vector<iovec> iov(batch.size());
    for (std::size_t i = 0; i < batch.size(); ++i) {
      iov[i] = {batch[i].data(), batch[i].size()};
      msgs[i].msg_hdr = {};
      msgs[i].msg_hdr.msg_name = &host_data;
      msgs[i].msg_hdr.msg_namelen = sizeof host_data;
      msgs[i].msg_hdr.msg_iov = &iov[i];
      msgs[i].msg_hdr.msg_iovlen = 1;
    }
    std::size_t done = 0;
    while (done < msgs.size()) {
      const int n = ::sendmmsg(data_fd, msgs.data() + done, static_cast<unsigned>(msgs.size() - done), 0);
      if (n <= 0) {
        if (errno == EINTR) continue;
        if (errno == ENOBUFS || errno == EAGAIN) {
          std::this_thread::sleep_for(std::chrono::microseconds(50));
          continue;
        }
        break;
      }
      done += static_cast<std::size_t>(n);
    }
    std::lock_guard lk(mu);
    stats.datagrams_sent += done;
    batch.clear();
  }

  void stream_loop() {
    std::mt19937 rng(o.seed);
    std::uniform_real_distribution<double> u(0, 1);
    const std::size_t total = o.stream.size();
    const std::size_t unit = o.frame_bytes ? o.frame_bytes : std::max<std::size_t>(1, total);
    std::uint32_t seq = 1;
    std::uint64_t offset = 0;     // stream bytes made into datagrams
    std::size_t burst_left = 0;
    std::vector<std::byte> held;  // a datagram held back (reordering)
    std::vector<std::vector<std::byte>> batch;
    clock_type::time_point t0{};
    bool streaming = false;
    std::uint64_t frames_reported = 0;
    auto make = [&](std::size_t n) {
      std::vector<std::byte> d(dca1000::data_header_bytes + n);
      dca1000::encode_data_header({seq, offset}, std::span<std::byte, dca1000::data_header_bytes>(d.data(), dca1000::data_header_bytes));
      for (std::size_t i = 0; i < n; ++i) d[dca1000::data_header_bytes + i] = o.stream[(offset + i) % total];
      ++seq;
      offset += n;
      return d;
    };
    auto emit = [&](std::vector<std::byte> d) {
      {
        std::lock_guard lk(mu);
        stats.payload_bytes += d.size() - dca1000::data_header_bytes;
      }
      if (burst_left == 0 && o.loss > 0 && u(rng) < o.loss) burst_left = std::max<std::size_t>(1, o.loss_burst);
      if (burst_left > 0) {
        --burst_left;
        std::lock_guard lk(mu);
        ++stats.dropped;
        return;
      }
      if (!held.empty()) {
        batch.push_back(std::move(d));
        batch.push_back(std::exchange(held, {}));
        return;
      }
      if (o.reorder > 0 && u(rng) < o.reorder) {
        held = std::move(d);
        return;
      }
      if (o.duplicate > 0 && u(rng) < o.duplicate) batch.push_back(d);
      batch.push_back(std::move(d));
    };
    while (!stopping) {
      bool go, flush;
      {
        std::unique_lock lk(mu);
        go = recording && (!o.wait_for_sensor || sensor_on) && !silent && total > 0;
        flush = std::exchange(flush_final, false);
      }
      if (restart.exchange(false)) {
        seq = 1;
        offset = 0;
        frames_reported = 0;
        held.clear();
        streaming = false;
      }
      if (flush && offset % unit != 0 && (o.loop || offset < total)) {
        // RECORD_STOP: the FPGA sends what it holds of the last frame as a short packet.
        const std::size_t frame_end = ((offset + unit - 1) / unit) * unit;
        while (offset < frame_end) emit(make(std::min<std::size_t>(payload, frame_end - offset)));
      }
      if (!go) {
        if (!held.empty()) batch.push_back(std::exchange(held, {}));
        send_batch(batch);
        streaming = false;
        std::unique_lock lk(mu);
        cv.wait_for(lk, std::chrono::milliseconds(20));
        continue;
      }
      if (!streaming) {
        streaming = true;
        t0 = clock_type::now();
      }
      const double elapsed = std::chrono::duration<double>(clock_type::now() - t0).count();
      std::uint64_t allowed = o.frame_period_s > 0
                                  ? (static_cast<std::uint64_t>(elapsed / o.frame_period_s) + 1) * unit
                                  : std::numeric_limits<std::uint64_t>::max();
      if (o.rate_mbps > 0) allowed = std::min<std::uint64_t>(allowed, static_cast<std::uint64_t>(o.rate_mbps * 1e6 / 8 * elapsed) + 64 * payload);
      if (!o.loop) allowed = std::min<std::uint64_t>(allowed, total);
      std::size_t sent_now = 0;
      while (offset + payload <= allowed && sent_now < 256) {
        emit(make(payload));
        ++sent_now;
      }
      if (!o.loop && offset < total && allowed == total && total - offset < payload) emit(make(total - offset));
      {
        std::lock_guard lk(mu);
        stats.frames = offset / unit;
      }
      send_batch(batch);
      if (o.on_frame_sent) {
        // Frames whose last byte has gone out (what is still held back for reordering has not).
        const std::uint64_t done = (offset - (held.empty() ? 0 : held.size() - dca1000::data_header_bytes)) / unit;
        const auto now = clock_type::now();
        while (frames_reported < done) o.on_frame_sent(frames_reported++, now);
      }
      if (sent_now < 256) {
        // Wait for the next frame (or for the rate to allow the next batch).
        std::unique_lock lk(mu);
        const double next = o.frame_period_s > 0 ? o.frame_period_s - std::fmod(elapsed, o.frame_period_s) : 0.0005;
        cv.wait_for(lk, std::chrono::duration<double>(std::min(next, o.rate_mbps > 0 ? 0.0005 : next)));
      }
    }
  }
};

dca1000_emulator::dca1000_emulator(std::unique_ptr<impl> p) : p_(std::move(p)) {}

pipeline::result<std::unique_ptr<dca1000_emulator>> dca1000_emulator::start(dca1000_emulator_options options) {
  auto p = std::make_unique<impl>();
  p->o = std::move(options);
  if (p->o.frame_bytes && p->o.stream.size() >= p->o.frame_bytes)
    p->o.stream.resize(p->o.stream.size() / p->o.frame_bytes * p->o.frame_bytes);  // whole frames only
  const auto& a = p->o.address;
  auto control = address_of(a.dca_ip, a.config_port);
  auto data = address_of(a.dca_ip, 0);
  auto hc = address_of(a.host_ip, a.config_port);
  auto hd = address_of(a.host_ip, a.data_port);
  for (const auto* r : {&control, &data, &hc, &hd})
    if (!*r) return tl::unexpected(r->error());
  p->host_control = *hc;
  p->host_data = *hd;
  auto cfd = bound(*control, "config port");
  if (!cfd) return tl::unexpected(cfd.error());
  p->control_fd = *cfd;
  auto dfd = bound(*data, "data sender");
  if (!dfd) return tl::unexpected(dfd.error());
  p->data_fd = *dfd;
  auto* raw = p.get();
  p->control_thread = std::thread([raw] { raw->control_loop(); });
  p->stream_thread = std::thread([raw] { raw->stream_loop(); });
  return std::unique_ptr<dca1000_emulator>(new dca1000_emulator(std::move(p)));
}

dca1000_emulator::~dca1000_emulator() { stop(); }

void dca1000_emulator::stop() {
  if (!p_) return;
  p_->stopping = true;
  p_->cv.notify_all();
  if (p_->control_thread.joinable()) p_->control_thread.join();
  if (p_->stream_thread.joinable()) p_->stream_thread.join();
}

void dca1000_emulator::sensor(bool running) {
  p_->sensor_on = running;
  p_->cv.notify_all();
}

void dca1000_emulator::set_silent(bool silent) {
  p_->silent = silent;
  p_->cv.notify_all();
}

void dca1000_emulator::restart_sequence() {
  p_->restart = true;
  p_->cv.notify_all();
}

void dca1000_emulator::send_system_error(std::uint16_t status) {
  p_->answer(static_cast<std::uint16_t>(dca1000::command::system_error), status);
}

dca1000_emulator_stats dca1000_emulator::stats() const {
  std::lock_guard lk(p_->mu);
  return p_->stats;
}

}  // namespace llmaterial::ingest
