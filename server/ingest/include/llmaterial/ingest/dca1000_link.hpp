#pragma once
/// Talking to a DCA1000EVM over UDP (formats.md §1, docs/live.md): the control protocol on the
/// config port (commands with timeouts and retries, the FPGA's asynchronous SYSTEM_ERROR records
/// interleaved with the answers) and the data port (a large receive buffer, datagrams accepted
/// only from the DCA1000's address, batches of recvmmsg, kernel drops from SO_RXQ_OVFL).
///
/// Both classes are blocking with bounded waits and meant for one dedicated thread (a live
/// source's); neither ever waits longer than the timeout it was given.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "llmaterial/ingest/dca1000.hpp"
#include "llmaterial/ingest/stream_assembler.hpp"
#include "llmaterial/pipeline/error.hpp"

namespace llmaterial::ingest {

/// Where the DCA1000 and this host are (TI's factory defaults).
struct dca1000_address {
  std::string dca_ip = "192.168.33.180";
  std::string host_ip = "192.168.33.30";
  std::uint16_t config_port = 4096;
  std::uint16_t data_port = 4098;
};

struct control_options {
  std::chrono::milliseconds timeout{1000};  ///< per try
  int tries = 3;
};

/// The config port. The host binds host_ip:config_port, where the FPGA sends its answers (as
/// TI's tools do), and sends to dca_ip:config_port.
class dca1000_control {
 public:
  /// Binds the socket. Errors: device when host_ip is not an address of this host or the port is
  /// taken ("does this host own 192.168.33.30?"); invalid_argument for an unparsable address.
  static pipeline::result<dca1000_control> open(const dca1000_address& address, const control_options& options = {});
  dca1000_control(dca1000_control&&) noexcept;
  dca1000_control& operator=(dca1000_control&&) noexcept;
  ~dca1000_control();

  /// Sends one command and waits for its answer (retrying on silence); returns the status word.
  /// SYSTEM_ERROR records that arrive meanwhile are kept (system_errors()); stray answers to
  /// other commands are skipped. Errors: device — no answer after all tries (naming the address
  /// and what to check), or the FPGA's status 1 for the command.
  pipeline::result<std::uint16_t> command(dca1000::command cmd, std::span<const std::uint8_t> data = {});
  /// SYSTEM_CONNECT then READ_FPGA_VERSION; returns the version ("2.9").
  pipeline::result<std::string> connect();
  /// CONFIG_FPGA_GEN and CONFIG_PACKET_DATA.
  pipeline::result<void> configure(const dca1000::fpga_config& fpga, const dca1000::packet_config& packets);
  pipeline::result<void> record_start();
  pipeline::result<void> record_stop();
  /// Reads whatever asynchronous records arrived (waiting at most `wait`), then returns and
  /// forgets every SYSTEM_ERROR status seen so far.
  std::vector<std::uint16_t> system_errors(std::chrono::milliseconds wait = std::chrono::milliseconds{0});
  const dca1000_address& address() const;

 private:
  struct impl;
  explicit dca1000_control(std::unique_ptr<impl> p);
  std::unique_ptr<impl> p_;
};

struct receiver_options {
  /// SO_RCVBUF asked for. The DCA1000's line rate (≈ 706 Mbit/s at a 5 µs packet delay, 88 MB/s)
  /// fills 32 MiB in ≈ 0.4 s, which covers a worker's longest pause; the kernel caps it at
  /// net.core.rmem_max unless the process may use SO_RCVBUFFORCE (root, CAP_NET_ADMIN).
  int receive_buffer_bytes = 32 << 20;  ///< 0 = leave the kernel's default (net.core.rmem_default)
  std::size_t batch = 64;  ///< datagrams per recvmmsg
};

/// The data port: binds host_ip:data_port and accepts datagrams from dca_ip only.
class dca1000_receiver {
 public:
  /// Errors: device when the address cannot be bound (naming it and the reason).
  static pipeline::result<dca1000_receiver> open(const dca1000_address& address, const receiver_options& options = {});
  dca1000_receiver(dca1000_receiver&&) noexcept;
  dca1000_receiver& operator=(dca1000_receiver&&) noexcept;
  ~dca1000_receiver();

  /// Receives for at most `duration` (returns earlier when nothing arrives for that long, or on
  /// interrupt()), pushing every datagram from the DCA1000 into `assembler`; frames go to `sink`.
  /// Datagrams from other addresses count in counters().foreign; the kernel's drop count goes
  /// to counters().kernel_drops. Returns the number of datagrams read.
  std::size_t receive_for(std::chrono::milliseconds duration, stream_assembler& assembler, const frame_sink& sink);
  /// Makes a running receive_for return soon (from any thread).
  void interrupt();
  /// The receive buffer the kernel granted (bytes, as getsockopt reports it).
  int receive_buffer_bytes() const;
  /// Set when the granted buffer is smaller than asked: what it means and how to raise it.
  const std::string& warning() const;
  std::uint16_t local_port() const;

 private:
  struct impl;
  explicit dca1000_receiver(std::unique_ptr<impl> p);
  std::unique_ptr<impl> p_;
};

/// net.core.rmem_max in bytes (0 when unreadable).
long read_rmem_max();

}  // namespace llmaterial::ingest
