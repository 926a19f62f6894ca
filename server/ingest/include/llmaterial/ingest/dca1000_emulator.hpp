#pragma once
/// A DCA1000EVM without the hardware (docs/live.md "Emulator"): answers the control protocol on
/// dca_ip:config_port (replies go to host_ip:config_port, as the FPGA's do) and, between
/// RECORD_START and RECORD_STOP, streams a byte stream — a capture, looped — as real data
/// datagrams from dca_ip to host_ip:data_port: 1456-byte payloads with sequence numbers and byte
/// counts, the short final packet on RECORD_STOP, paced by the frame period or a line rate.
/// Faults for tests and for trying the daemon's counters: loss (in bursts), reordering,
/// duplication, a silent control port, a restart (sequence numbers start again).
///
/// Two threads (control, stream), started by start() and joined by stop() or the destructor.
/// The fault setters are thread-safe.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "llmaterial/ingest/dca1000_link.hpp"
#include "llmaterial/pipeline/error.hpp"

namespace llmaterial::ingest {

struct dca1000_emulator_options {
  dca1000_address address{"127.0.0.2", "127.0.0.1", 4096, 4098};
  std::vector<std::byte> stream;     ///< header-less capture bytes, whole frames (looped)
  std::size_t frame_bytes = 0;       ///< pacing unit; 0 = the whole stream is one unit
  double frame_period_s = 0.1;       ///< one frame's bytes per period; 0 = as fast as rate_mbps allows
  double rate_mbps = 0;              ///< cap on the payload line rate (0 = none)
  bool loop = true;                  ///< false: stream once, then stay idle until RECORD_STOP
  /// Streaming needs RECORD_START and, when this is set, also the radar's sensorStart
  /// (sensor(true) from the emulated radar), as on the real bench.
  bool wait_for_sensor = false;
  double loss = 0;                   ///< probability that a loss burst starts at a datagram
  std::size_t loss_burst = 1;        ///< datagrams lost per burst
  double reorder = 0;                ///< probability that a datagram is held back behind the next
  double duplicate = 0;              ///< probability that a datagram is sent twice
  std::uint32_t seed = 1;
  std::uint16_t fpga_version = (9u << 7) | 2u;  ///< "2.9"
  /// Called on the stream thread when the datagram holding frame k's last byte has been sent
  /// (k counts from RECORD_START): benchmarks measure frame-to-parameters latency from it.
  std::function<void(std::uint64_t frame, std::chrono::steady_clock::time_point sent)> on_frame_sent;
};

struct dca1000_emulator_stats {
  std::uint64_t datagrams_sent = 0;  ///< including duplicates
  std::uint64_t payload_bytes = 0;   ///< distinct payload bytes streamed
  std::uint64_t dropped = 0;         ///< datagrams left out on purpose (loss)
  std::uint64_t frames = 0;          ///< whole frames streamed
  std::uint64_t commands = 0;        ///< well-formed requests answered
  bool recording = false;
};

class dca1000_emulator {
 public:
  /// Binds dca_ip:config_port (and dca_ip as the data sender). Errors: device when the address
  /// cannot be bound (on Linux all of 127.0.0.0/8 is local, so 127.0.0.2 works without set-up).
  static pipeline::result<std::unique_ptr<dca1000_emulator>> start(dca1000_emulator_options options);
  ~dca1000_emulator();
  void stop();

  /// The radar's sensorStart / sensorStop (wired to the emulated radar's callbacks).
  void sensor(bool running);
  /// Fault: stop answering commands (and stop streaming) until set back.
  void set_silent(bool silent);
  /// Fault: a power cycle — the stream starts again at sequence 1, byte 0.
  void restart_sequence();
  /// Sends one asynchronous SYSTEM_ERROR record with `status` to the host.
  void send_system_error(std::uint16_t status);
  dca1000_emulator_stats stats() const;

 private:
  struct impl;
  explicit dca1000_emulator(std::unique_ptr<impl> p);
  std::unique_ptr<impl> p_;
};

}  // namespace llmaterial::ingest
