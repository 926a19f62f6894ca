#pragma once
/// An emulated IWR6843 running the mmWave SDK 3.x out-of-box demo, as seen on its CLI UART: a
/// pseudo-terminal (openpty, raw mode like the real UART) whose far end behaves like the firmware
/// (formats.md §4): banner and `mmwDemo:/>` prompt, echo of every received character, CR taken as
/// LF, `\n\r` line ends; `Done` to the SDK commands with the right argument count, `Error: Invalid
/// usage of the CLI command` + `Error -1` to a wrong count, `'<word>' is not recognized as a CLI
/// command`, `Skipped` to `%` lines, `Ignored: …` to sensorStart twice, sensorStop when stopped and
/// configuration while running. sensorStart/sensorStop fire callbacks (the DCA1000 emulator starts
/// and stops its stream on them). Faults for tests: go silent, answer `Error <n>` to a command,
/// disappear (the master is closed: the port vanishes under its client).
/// The emulator runs on its own thread from start() until stop(), disappear() or destruction.
/// The fault setters and observers may be called from any thread; stop() and disappear() from
/// one controlling thread (the owner's), never from a callback.
#include <chrono>
#include <functional>
#include <future>
#include <memory>
#include <string>
#include <vector>

#include "llmaterial/pipeline/error.hpp"

namespace llmaterial::ingest {

using pipeline::result;

struct radar_emulator_options {
  /// If set, a symlink made at this path to the pty (e.g. /tmp/llmaterial-radar), so a user can
  /// point at a stable name; an existing symlink there is replaced, any other file is an error.
  /// Removed when the emulator stops.
  std::string link_path;
  bool echo = true;                ///< echo received characters (the SDK UART driver's default)
  std::string line_end = "\n\r";   ///< what each printed LF becomes (the firmware inserts CR after LF)
  std::string prompt = "mmwDemo:/>";
  /// Print the banner and the first prompt when the first byte arrives (a board that boots as
  /// the host connects) instead of at start (where a client that flushes its input never sees it).
  bool boot_on_first_input = false;
  /// Refuse sensorStart until every command the xwr68xx demo checks has been sent since flushCfg
  /// (its guiMonitor, cfarCfg, … list). Off by default: the short cfgs in shared/data/real lack
  /// them; the mmWave ones (channelCfg, adcCfg, adcbufCfg, profileCfg, chirpCfg, frameCfg,
  /// lvdsStreamCfg) are always required.
  bool require_demo_config = false;
  /// Called on the emulator's thread when the sensor starts / stops, before `Done` is written (so
  /// a client that has read Done knows they have run). May be empty.
  std::function<void()> on_sensor_start;
  std::function<void()> on_sensor_stop;
};

class radar_emulator {
 public:
  /// Opens a pty pair, sets the slave raw, makes the symlink and starts the thread.
  /// Errors: io (openpty or the symlink failed), invalid_argument (link_path is a regular file or
  /// a directory).
  static result<std::unique_ptr<radar_emulator>> start(radar_emulator_options options);
  radar_emulator(const radar_emulator&) = delete;
  radar_emulator& operator=(const radar_emulator&) = delete;
  /// stop().
  ~radar_emulator();

  /// The slave side a client opens, e.g. /dev/pts/7 (stays valid until the emulator stops).
  const std::string& device() const noexcept { return device_; }
  /// The symlink, or empty.
  const std::string& link_path() const noexcept { return options_.link_path; }

  /// Every line received, in order (comments and faulted ones too), without line ends.
  std::vector<std::string> received() const;
  bool sensor_running() const;
  int sensor_starts() const;  ///< times the sensor was started (on_sensor_start calls)

  // Faults. A `command` matches a line whose first word equals it.
  /// From now on (or from the first line that is `command`) read and discard everything: no
  /// echo, no answer, no prompt — a firmware that hangs.
  void go_silent(std::string command = {});
  /// Answer `Error <code>` (after `Error: <explanation>` if not empty) to every `command` line.
  void fail_command(std::string command, int code = -2, std::string explanation = {});
  /// Close the master now (or when a `command` line arrives, after its echo): the port vanishes
  /// under its client, as a board unplugged mid-run. The thread ends; the symlink is removed.
  void disappear(std::string command = {});

  /// Answer every line only this long after its echo (a firmware busy in a slow handler).
  void delay_answers(std::chrono::milliseconds delay);
  /// Undo go_silent, fail_command, delay_answers and a pending disappear(command).
  void resume();

  /// Ends the thread and closes the pty; idempotent.
  void stop();

 private:
  struct state;
  radar_emulator(radar_emulator_options options, int master, int slave, std::string device);
  void run(std::promise<void>& booted);
  radar_emulator_options options_;
  std::string device_;
  std::unique_ptr<state> state_;
};

}  // namespace llmaterial::ingest
