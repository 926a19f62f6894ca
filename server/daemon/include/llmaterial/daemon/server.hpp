#pragma once
/// `llmaterial serve`: HTTP/1.1 and WebSocket on one port (Boost.Asio + Beast).
/// Threads: `io_threads` run the io_context (every connection on its own strand); a DSP worker pool
/// (`workers`) runs analyses; one serial database executor owns the knowledge base and the
/// daemon's SQLite history, so no io thread ever waits on SQLite, the DSP or an LLM.
/// Shutdown (stop(), or SIGINT/SIGTERM in run_until_signal): stop accepting, let running jobs finish
/// up to shutdown_timeout_s, close WebSockets with a close frame, close SQLite.
#include <memory>

#include "llmaterial/daemon/settings.hpp"
#include "llmaterial/dsp/em_estimation.hpp"
#include "llmaterial/pipeline/error.hpp"

namespace llmaterial::daemon {

/// Tells the C allocator to keep freed blocks for reuse instead of returning them to the kernel
/// (mmap threshold 32 MiB, trim threshold 256 MiB). A request's buffers (uploads, radar cubes:
/// megabytes each) then reuse memory already mapped; otherwise every request page-faults its
/// buffers in afresh, which on a virtual machine is most of the decode time (36 → 1.3 ms for the
/// demo's 6 MiB). The cost: RSS stays at the peak working set (docs/performance.md). Called by
/// server::start; process-wide and idempotent.
void tune_allocator_for_reuse() noexcept;

class server {
 public:
  /// Opens the stores, binds and starts accepting. Errors: io (cannot bind: the message names the
  /// address), storage, invalid_argument.
  static pipeline::result<std::unique_ptr<server>> start(daemon_settings settings);
  ~server();
  /// The bound port (the ephemeral one when settings.port was 0).
  unsigned short port() const noexcept;
  /// Graceful stop (idempotent; returns when everything is closed).
  void stop();
  /// Stores a calibration made elsewhere (the demo, a CLI calibrate) under `name`, optionally
  /// making it active; an identical one already stored (same name, fingerprint and K) is reused.
  /// Returns its id. Errors: storage.
  pipeline::result<long long> import_calibration(const dsp::calibration& cal, const std::string& name, bool make_active);
  /// Blocks until SIGINT or SIGTERM, then stop().
  void run_until_signal();

  struct impl;

 private:
  explicit server(std::unique_ptr<impl> p);
  std::unique_ptr<impl> impl_;
};

}  // namespace llmaterial::daemon
