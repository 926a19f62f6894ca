#pragma once
/// A live source of radar frames, running on its own thread (docs/live.md): a DCA1000 over UDP
/// (with the radar configured over its serial CLI, or by other means), or a replayed capture
/// file paced at its frame period. Both hand whole frames to the same callback, which is all the
/// daemon sees of them: the live path after the source is one path.
///
/// Lifecycle: starting → configuring → streaming → stopped, or error (with a message) from any
/// of them. stop() asks, join() waits (bounded by the stop grace plus the control timeouts).
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "llmaterial/dsp/radar_config.hpp"
#include "llmaterial/ingest/dca1000_link.hpp"
#include "llmaterial/ingest/stream_assembler.hpp"
#include "llmaterial/pipeline/error.hpp"

namespace llmaterial::ingest {

enum class source_state { starting, configuring, streaming, stopped, error };
/// "starting", "configuring", "streaming", "stopped", "error" (docs/api.md).
std::string_view to_string(source_state s) noexcept;

/// What a source reports about itself.
struct source_status {
  source_state state = source_state::starting;
  std::string error;                  ///< empty unless state is error
  stream_counters counters;
  double fps = 0;                     ///< frames handed on per second (moving over the last ~2 s)
  std::vector<std::string> warnings;  ///< e.g. a capped receive buffer, SYSTEM_ERROR records
  std::string fpga_version;           ///< DCA1000 only
  int receive_buffer_bytes = 0;       ///< DCA1000 only
  std::uint64_t replayed_loops = 0;   ///< replay only
};

/// A frame as the source hands it on: valid during the callback only (copy what you keep).
struct source_frame {
  std::uint64_t number = 0;
  std::span<const std::byte> bytes;
  std::uint64_t lost_bytes = 0;
  std::chrono::steady_clock::time_point complete_at;  ///< when its last byte was in
};
/// Runs on the source's thread; must not block for long (queue the work elsewhere).
using frame_callback = std::function<void(const source_frame&)>;
/// Runs on the source's thread whenever the state changes.
using state_callback = std::function<void(source_state)>;

class live_source {
 public:
  virtual ~live_source() = default;
  virtual void stop() = 0;
  virtual void join() = 0;
  virtual source_status status() const = 0;
};

/// Hooks to the radar itself (its serial CLI): configure without sensorStart, then start after
/// RECORD_START, stop before RECORD_STOP. Unset = the radar is started by other means.
struct radar_hooks {
  std::function<pipeline::result<void>()> configure;
  std::function<pipeline::result<void>()> start;
  std::function<pipeline::result<void>()> stop;
};

/// The hooks for a radar on its serial CLI (`device`, e.g. /dev/ttyACM0): configure opens the
/// port and sends `cfg_text` (radar_cli::send_config: no comments, no sensorStart), start sends
/// sensorStart, stop sends sensorStop and closes the port. Used by sources and `llmaterial record`.
radar_hooks serial_radar_hooks(const std::string& device, std::string cfg_text, std::string cfg_name);

struct dca1000_source_options {
  dca1000_address address;
  std::size_t frame_bytes = 0;  ///< radar_config::derived.bytes_per_frame
  dca1000::fpga_config fpga;
  dca1000::packet_config packets;
  control_options control;
  receiver_options receiver;
  assembler_options assembler;  ///< frame_bytes is set from above
  radar_hooks radar;
  /// After RECORD_STOP, how long to wait for the short final packet (the FPGA sends it up to
  /// ~2 s late).
  std::chrono::milliseconds stop_grace{2000};
  /// A warning is raised when no datagram arrives for this long while streaming.
  std::chrono::milliseconds quiet_warning{3000};
};

/// Starts the thread at once; errors (a port that cannot be bound, a DCA1000 that does not
/// answer, a radar that refuses the cfg) end in state error with the message.
std::unique_ptr<live_source> start_dca1000_source(dca1000_source_options options, frame_callback on_frame,
                                                  state_callback on_state = {});

struct replay_options {
  /// One capture (a `_Raw_0.bin` pulls in its siblings) or every capture in a folder, in name order.
  std::filesystem::path capture;
  dsp::radar_config cfg;        ///< the captures' radar config (frame size; framing is removed)
  double frame_period_s = 0.1;  ///< the cfg's frame periodicity
  double speed = 1.0;           ///< > 0; 2 = twice as fast; the period is frame_period_s / speed
  bool loop = false;
};
/// The captures a replay of `path` plays, in order (a file, or a folder's `.bin` files without
/// the `_Raw_1…` continuations). Errors: not_found, io, invalid_argument (no capture in the folder).
pipeline::result<std::vector<std::filesystem::path>> replay_files(const std::filesystem::path& path);
std::unique_ptr<live_source> start_replay_source(replay_options options, frame_callback on_frame,
                                                 state_callback on_state = {});

}  // namespace llmaterial::ingest
