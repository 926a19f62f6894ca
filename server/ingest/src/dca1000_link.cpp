// The DCA1000's UDP ports on plain POSIX sockets: poll() bounds every wait, recvmmsg() reads the
// data port in batches (one system call per up to 64 datagrams, which line rate needs) and its
// control messages carry SO_RXQ_OVFL's drop counter — neither is reachable through Asio's
// datagram socket, so this file uses the native calls directly.
#include "llmaterial/ingest/dca1000_link.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

namespace llmaterial::ingest {

using pipeline::error_kind;
using pipeline::fail;

namespace {

std::string endpoint_text(const std::string& ip, std::uint16_t port) { return ip + ":" + std::to_string(port); }

pipeline::result<sockaddr_in> parse_address(const std::string& ip, std::uint16_t port, const char* what) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  if (inet_pton(AF_INET, ip.c_str(), &a.sin_addr) != 1)
    return fail(error_kind::invalid_argument, std::string(what) + " '" + ip + "' is not an IPv4 address", what);
  return a;
}

struct fd_guard {
  int fd = -1;
  fd_guard() = default;
  explicit fd_guard(int f) : fd(f) {}
  fd_guard(fd_guard&& o) noexcept : fd(std::exchange(o.fd, -1)) {}
  fd_guard& operator=(fd_guard&& o) noexcept {
    if (this != &o) reset(std::exchange(o.fd, -1));
    return *this;
  }
  ~fd_guard() { reset(); }
  void reset(int f = -1) {
    if (fd >= 0) ::close(fd);
    fd = f;
  }
};

pipeline::result<fd_guard> bound_udp_socket(const std::string& ip, std::uint16_t port, const char* role) {
  auto addr = parse_address(ip, port, "host_ip");
  if (!addr) return tl::unexpected(addr.error());
  fd_guard s(::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0));
  if (s.fd < 0) return fail(error_kind::device, std::string("cannot create a UDP socket: ") + std::strerror(errno));
  const int one = 1;
  ::setsockopt(s.fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (::bind(s.fd, reinterpret_cast<const sockaddr*>(&*addr), sizeof *addr) != 0) {
    const int e = errno;
    std::string msg = std::string("cannot bind the ") + role + " port " + endpoint_text(ip, port) + ": " + std::strerror(e);
    if (e == EADDRNOTAVAIL)
      msg += " — does this host own " + ip + "? Give the network interface facing the DCA1000 that address (e.g. `ip addr add " +
             ip + "/24 dev eth0`)";
    else if (e == EADDRINUSE)
      msg += " — another program (mmWave Studio, DCA1000EVM_CLI, another source) is using it";
    return fail(error_kind::device, msg, endpoint_text(ip, port));
  }
  return s;
}

bool wait_readable(int fd, int extra_fd, std::chrono::milliseconds timeout) {
  pollfd p[2] = {{fd, POLLIN, 0}, {extra_fd, POLLIN, 0}};
  const int n = ::poll(p, extra_fd >= 0 ? 2 : 1, static_cast<int>(std::max<long long>(0, timeout.count())));
  return n > 0 && (p[0].revents & POLLIN);
}

}  // namespace

long read_rmem_max() {
  std::ifstream in("/proc/sys/net/core/rmem_max");
  long v = 0;
  in >> v;
  return in ? v : 0;
}

// ---- control ------------------------------------------------------------------------------

struct dca1000_control::impl {
  dca1000_address address;
  control_options options;
  fd_guard sock;
  sockaddr_in dca{};
  std::vector<std::uint16_t> errors;
};

dca1000_control::dca1000_control(std::unique_ptr<impl> p) : p_(std::move(p)) {}
dca1000_control::dca1000_control(dca1000_control&&) noexcept = default;
dca1000_control& dca1000_control::operator=(dca1000_control&&) noexcept = default;
dca1000_control::~dca1000_control() = default;
const dca1000_address& dca1000_control::address() const { return p_->address; }

pipeline::result<dca1000_control> dca1000_control::open(const dca1000_address& address, const control_options& options) {
  auto dca = parse_address(address.dca_ip, address.config_port, "dca_ip");
  if (!dca) return tl::unexpected(dca.error());
  auto sock = bound_udp_socket(address.host_ip, address.config_port, "config");
  if (!sock) return tl::unexpected(sock.error());
  auto p = std::make_unique<impl>();
  p->address = address;
  p->options = options;
  p->options.tries = std::max(1, options.tries);
  p->sock = std::move(*sock);
  p->dca = *dca;
  return dca1000_control(std::move(p));
}

pipeline::result<std::uint16_t> dca1000_control::command(dca1000::command cmd, std::span<const std::uint8_t> data) {
  const auto req = dca1000::encode_command(cmd, data);
  const auto code = static_cast<std::uint16_t>(cmd);
  const std::string where = endpoint_text(p_->address.dca_ip, p_->address.config_port);
  std::byte buf[2048];
  for (int attempt = 0; attempt < p_->options.tries; ++attempt) {
    if (::sendto(p_->sock.fd, req.data(), req.size(), 0, reinterpret_cast<const sockaddr*>(&p_->dca), sizeof p_->dca) < 0) {
      const int e = errno;
      return fail(error_kind::device, "cannot send " + dca1000::name(code) + " to the DCA1000: " + std::strerror(e) +
                                          (e == ENETUNREACH || e == EHOSTUNREACH ? " — is the Ethernet cable in and the interface up?" : ""),
                  where);
    }
    const auto deadline = std::chrono::steady_clock::now() + p_->options.timeout;
    for (;;) {
      const auto left = std::chrono::ceil<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0 || !wait_readable(p_->sock.fd, -1, left)) break;
      sockaddr_in from{};
      socklen_t flen = sizeof from;
      const ssize_t n = ::recvfrom(p_->sock.fd, buf, sizeof buf, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&from), &flen);
      if (n < 0) continue;
      if (from.sin_addr.s_addr != p_->dca.sin_addr.s_addr) continue;  // only the DCA1000 may answer
      const auto r = dca1000::decode_response(std::span<const std::byte>(buf, static_cast<std::size_t>(n)));
      if (!r) continue;
      if (r->code == static_cast<std::uint16_t>(dca1000::command::system_error)) {
        p_->errors.push_back(r->status);
        continue;
      }
      if (r->code != code) continue;  // a late answer to an earlier try of another command
      if (cmd != dca1000::command::read_fpga_version && r->status != 0)
        return fail(error_kind::device, "the DCA1000 refused " + dca1000::name(code) + " (status " + std::to_string(r->status) +
                                            ") — is SW2.5 at CONFIG_VIA_SW, and the FPGA idle (RECORD_STOP first)?",
                    where);
      return r->status;
    }
  }
  std::ostringstream os;
  os << "no answer from the DCA1000 at " << where << " to " << dca1000::name(code) << " after " << p_->options.tries
     << (p_->options.tries == 1 ? " try" : " tries") << " (" << p_->options.timeout.count() << " ms each) — does this host own "
     << p_->address.host_ip << ", is the DCA1000 powered (and its FPGA LEDs lit), and is the cable on its Ethernet port?";
  return fail(error_kind::device, os.str(), where);
}

pipeline::result<std::string> dca1000_control::connect() {
  if (auto r = command(dca1000::command::system_connect); !r) return tl::unexpected(r.error());
  auto v = command(dca1000::command::read_fpga_version);
  if (!v) return tl::unexpected(v.error());
  return dca1000::fpga_version_text(*v);
}

pipeline::result<void> dca1000_control::configure(const dca1000::fpga_config& fpga, const dca1000::packet_config& packets) {
  const auto g = dca1000::encode(fpga);
  if (auto r = command(dca1000::command::config_fpga_gen, g); !r) return tl::unexpected(r.error());
  const auto p = dca1000::encode(packets);
  if (auto r = command(dca1000::command::config_packet_data, p); !r) return tl::unexpected(r.error());
  return {};
}

pipeline::result<void> dca1000_control::record_start() {
  if (auto r = command(dca1000::command::record_start); !r) return tl::unexpected(r.error());
  return {};
}

pipeline::result<void> dca1000_control::record_stop() {
  if (auto r = command(dca1000::command::record_stop); !r) return tl::unexpected(r.error());
  return {};
}

std::vector<std::uint16_t> dca1000_control::system_errors(std::chrono::milliseconds wait) {
  std::byte buf[64];
  const auto deadline = std::chrono::steady_clock::now() + wait;
  for (;;) {
    const auto left = std::chrono::ceil<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (!wait_readable(p_->sock.fd, -1, std::max(left, std::chrono::milliseconds{0}))) break;
    sockaddr_in from{};
    socklen_t flen = sizeof from;
    const ssize_t n = ::recvfrom(p_->sock.fd, buf, sizeof buf, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&from), &flen);
    if (n < 0 || from.sin_addr.s_addr != p_->dca.sin_addr.s_addr) continue;
    const auto r = dca1000::decode_response(std::span<const std::byte>(buf, static_cast<std::size_t>(n)));
    if (r && r->code == static_cast<std::uint16_t>(dca1000::command::system_error)) p_->errors.push_back(r->status);
  }
  return std::exchange(p_->errors, {});
}

// ---- data ---------------------------------------------------------------------------------

struct dca1000_receiver::impl {
  dca1000_address address;
  receiver_options options;
  fd_guard sock;
  fd_guard wake;  // eventfd: interrupt()
  in_addr dca{};
  int granted = 0;
  std::string warning;
  std::uint16_t port = 0;
  std::vector<std::byte> buffers;
  std::vector<mmsghdr> msgs;
  std::vector<iovec> iovs;
  std::vector<sockaddr_in> froms;
  std::vector<std::array<char, CMSG_SPACE(sizeof(std::uint32_t))>> controls;
  static constexpr std::size_t slot_bytes = 2048;  // > 1466, so an oversized datagram is seen whole enough to refuse
};

dca1000_receiver::dca1000_receiver(std::unique_ptr<impl> p) : p_(std::move(p)) {}
dca1000_receiver::dca1000_receiver(dca1000_receiver&&) noexcept = default;
dca1000_receiver& dca1000_receiver::operator=(dca1000_receiver&&) noexcept = default;
dca1000_receiver::~dca1000_receiver() = default;
int dca1000_receiver::receive_buffer_bytes() const { return p_->granted; }
const std::string& dca1000_receiver::warning() const { return p_->warning; }
std::uint16_t dca1000_receiver::local_port() const { return p_->port; }

pipeline::result<dca1000_receiver> dca1000_receiver::open(const dca1000_address& address, const receiver_options& options) {
  auto dca = parse_address(address.dca_ip, address.data_port, "dca_ip");
  if (!dca) return tl::unexpected(dca.error());
  auto sock = bound_udp_socket(address.host_ip, address.data_port, "data");
  if (!sock) return tl::unexpected(sock.error());
  auto p = std::make_unique<impl>();
  p->address = address;
  p->options = options;
  p->options.batch = std::clamp<std::size_t>(options.batch, 1, 1024);
  p->dca = dca->sin_addr;
  // The buffer: SO_RCVBUFFORCE passes net.core.rmem_max when we may (root); else SO_RCVBUF,
  // which the kernel caps. Linux reports twice the value set (its bookkeeping overhead).
  const int want = std::max(0, options.receive_buffer_bytes);  // 0: leave the kernel's default
  if (want > 0 && ::setsockopt(sock->fd, SOL_SOCKET, SO_RCVBUFFORCE, &want, sizeof want) != 0)
    ::setsockopt(sock->fd, SOL_SOCKET, SO_RCVBUF, &want, sizeof want);
  socklen_t len = sizeof p->granted;
  ::getsockopt(sock->fd, SOL_SOCKET, SO_RCVBUF, &p->granted, &len);
  if (p->granted / 2 < want) {
    const long rmem = read_rmem_max();
    std::ostringstream os;
    os << "the kernel granted a " << (p->granted / 2) / 1024 << " KiB receive buffer on the data port (asked for "
       << want / 1024 << " KiB; net.core.rmem_max = " << rmem << "): at the DCA1000's full rate (≈ 88 MB/s) that holds "
       << (p->granted / 2) / 88.0e3 << " ms of datagrams, so a busy moment drops some. Raise the cap: `sysctl -w net.core.rmem_max="
       << (want > 0 ? want : (32 << 20)) << "` (docs/live.md)";
    p->warning = os.str();
  }
  const int one = 1;
  ::setsockopt(sock->fd, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one);
  sockaddr_in local{};
  socklen_t llen = sizeof local;
  ::getsockname(sock->fd, reinterpret_cast<sockaddr*>(&local), &llen);
  p->port = ntohs(local.sin_port);
  p->sock = std::move(*sock);
  p->wake = fd_guard(::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC));
  const std::size_t b = p->options.batch;
  p->buffers.resize(b * impl::slot_bytes);
  p->msgs.resize(b);
  p->iovs.resize(b);
  p->froms.resize(b);
  p->controls.resize(b);
  return dca1000_receiver(std::move(p));
}

void dca1000_receiver::interrupt() {
  if (p_ && p_->wake.fd >= 0) {
    const std::uint64_t one = 1;
    [[maybe_unused]] auto n = ::write(p_->wake.fd, &one, sizeof one);
  }
}

std::size_t dca1000_receiver::receive_for(std::chrono::milliseconds duration, stream_assembler& assembler,
                                          const frame_sink& sink) {
  auto& s = *p_;
  std::size_t total = 0;
  const auto deadline = std::chrono::steady_clock::now() + duration;
  for (;;) {
    const auto left = std::chrono::ceil<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    if (!wait_readable(s.sock.fd, s.wake.fd, left)) {
      std::uint64_t v;
      if (::read(s.wake.fd, &v, sizeof v) > 0) break;  // interrupted
      break;                                           // quiet for the whole duration
    }
    // Drain what is queued in batches before polling again.
    for (;;) {
      for (std::size_t i = 0; i < s.msgs.size(); ++i) {
        s.iovs[i] = {s.buffers.data() + i * impl::slot_bytes, impl::slot_bytes};
        auto& h = s.msgs[i].msg_hdr;
        h = {};
        h.msg_name = &s.froms[i];
        h.msg_namelen = sizeof(sockaddr_in);
        h.msg_iov = &s.iovs[i];
        h.msg_iovlen = 1;
        h.msg_control = s.controls[i].data();
        h.msg_controllen = s.controls[i].size();
      }
      const int n = ::recvmmsg(s.sock.fd, s.msgs.data(), static_cast<unsigned>(s.msgs.size()), MSG_DONTWAIT, nullptr);
      if (n <= 0) break;
      auto& c = assembler.counters();
      for (int i = 0; i < n; ++i) {
        const auto& m = s.msgs[static_cast<std::size_t>(i)];
        for (cmsghdr* cm = CMSG_FIRSTHDR(&m.msg_hdr); cm; cm = CMSG_NXTHDR(const_cast<msghdr*>(&m.msg_hdr), cm)) {
          if (cm->cmsg_level == SOL_SOCKET && cm->cmsg_type == SO_RXQ_OVFL) {
            std::uint32_t drops = 0;
            std::memcpy(&drops, CMSG_DATA(cm), sizeof drops);
            c.kernel_drops = drops;
          }
        }
        if (s.froms[static_cast<std::size_t>(i)].sin_addr.s_addr != s.dca.s_addr) {
          ++c.foreign;
          continue;
        }
        const std::size_t len = std::min<std::size_t>(m.msg_len, impl::slot_bytes);
        assembler.push(std::span<const std::byte>(s.buffers.data() + static_cast<std::size_t>(i) * impl::slot_bytes, len), sink);
      }
      total += static_cast<std::size_t>(n);
      if (static_cast<std::size_t>(n) < s.msgs.size()) break;
      if (std::chrono::steady_clock::now() >= deadline) return total;
    }
  }
  return total;
}

}  // namespace llmaterial::ingest
