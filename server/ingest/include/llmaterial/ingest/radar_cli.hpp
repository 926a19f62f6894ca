#pragma once
/// A client of the radar's CLI UART (mmWave SDK 3.x out-of-box demo, formats.md §4): opens the
/// port 115200 8N1 raw, sends one command line at a time and waits for the `mmwDemo:/>` prompt
/// before the next, and parses the answer (`Done`, `Error <n>` with its `Error: …` explanations,
/// `'<cmd>' is not recognized as a CLI command`, `Ignored: …`, `Skipped`). Any CR/LF mix, the echo
/// of the command (or its absence), blank lines, a boot banner and partial reads are tolerated.
/// Every wait is bounded: a radar that stops answering is a `device` error after the timeout, a
/// port that goes away is a `device` error at once; nothing blocks without a deadline.
/// Errors are `pipeline::error` (kinds device, invalid_argument, invalid_config).
#include <chrono>
#include <cstddef>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "llmaterial/pipeline/error.hpp"

namespace llmaterial::ingest {

using pipeline::result;

/// The demo's prompt, printed without a line end when the CLI waits for the next line.
inline constexpr std::string_view default_prompt = "mmwDemo:/>";
/// The firmware reads at most this many characters per line (a 256-byte buffer with its NUL).
inline constexpr std::size_t max_cli_line = 255;

struct radar_cli_options {
  std::string device;                               ///< the CLI port: /dev/ttyACM0, /dev/ttyUSB0, a pty
  unsigned baud = 115200;
  std::chrono::milliseconds command_timeout{2000};  ///< from sending a command to its prompt
  std::chrono::milliseconds prompt_timeout{3000};   ///< open: from the empty line to the first prompt
  /// open: after a prompt, this much silence means the radar is idle (a board that was booting may
  /// print its banner and prompt and then answer the empty line with another prompt).
  std::chrono::milliseconds settle_time{100};
  std::string prompt = std::string(default_prompt);
};

/// How the radar ended its answer to one line.
enum class reply_status {
  none,            ///< a prompt with neither status line (the answer to an empty line)
  done,            ///< `Done` (also after `Ignored: …`)
  error,           ///< a line starting with `Error` (`Error <n>`, usually after `Error: …` lines)
  not_recognized,  ///< `'<word>' is not recognized as a CLI command`
  skipped          ///< `Skipped` (a `%` comment line reached the firmware)
};

/// The radar's answer to one line.
struct cli_reply {
  std::string command;             ///< the line that was sent (whitespace collapsed)
  std::vector<std::string> lines;  ///< every line after the echo, trimmed, blank ones dropped, status line included
  reply_status status = reply_status::none;
  int error_code = 0;              ///< n of `Error <n>`; 0 if there was none
  bool ignored = false;            ///< an `Ignored: …` line came (the firmware took no action, yet says Done)
  bool echoed = false;             ///< the command's echo was seen
};

/// Incremental parser of one answer: bytes in as they arrive, complete once the prompt has come.
/// Line ends are CR or LF in any mix (`\n\r` from the firmware, `\r\n`, lone CR or LF); the first
/// line equal to the command is its echo; text glued before the prompt counts as a line. A value
/// type, no I/O; radar_cli uses one per command, tests feed it byte strings split anywhere.
class cli_reply_parser {
 public:
  explicit cli_reply_parser(std::string command, std::string prompt = std::string(default_prompt));
  /// Consumes bytes up to and including the prompt; returns how many it took (all of them unless
  /// the prompt ended the answer inside `bytes`). After complete() it takes nothing.
  std::size_t feed(std::string_view bytes);
  bool complete() const noexcept { return complete_; }
  /// The answer so far (status none until a status line has come); final once complete().
  cli_reply reply() const;
  /// Bytes consumed so far.
  std::size_t bytes_seen() const noexcept { return bytes_seen_; }
  /// The last received text (at most ~200 bytes, line ends shown as ⏎), for error messages.
  std::string tail() const;

 private:
  void end_line();
  std::string command_;
  std::string prompt_;
  std::string partial_;
  std::vector<std::string> lines_;
  std::string tail_;
  std::size_t bytes_seen_ = 0;
  bool tail_cut_ = false;
  bool echoed_ = false;
  bool complete_ = false;
};

/// A radar CLI session on one serial port. Not thread-safe: one owner thread (a live source's).
/// Movable, not copyable; owns the port, which close() or the destructor closes (never sends
/// anything on the way out: stopping the sensor is the caller's decision).
class radar_cli {
 public:
  /// Opens `options.device` 115200 8N1 raw without flow control, discards stale input, sends an
  /// empty line and waits for the prompt (then for `settle_time` of silence).
  /// Errors: device — cannot open (no such port, permission, busy), not a serial port, no prompt
  /// within prompt_timeout ("is this the CLI port…?"), the port went away.
  static result<radar_cli> open(const radar_cli_options& options);
  radar_cli(radar_cli&&) noexcept;
  radar_cli& operator=(radar_cli&&) noexcept;
  ~radar_cli();

  /// Sends one line (whitespace runs collapsed to one space) and waits for the prompt; returns the
  /// parsed answer whatever its status — Error and not-recognized answers are values here.
  /// Input left from before is discarded first; after a timeout the next call first resyncs
  /// (empty line, prompt, settle_time of silence, within prompt_timeout), so a late answer to the
  /// timed-out line is never taken for this one's.
  /// Errors: invalid_argument (empty, a line end inside, longer than max_cli_line); device (no
  /// prompt within command_timeout, more than 64 KiB without a prompt, the port went away, closed).
  result<cli_reply> command(std::string_view line);

  /// Sends the cfg's commands in order: blank and `%` lines are not sent, and neither is
  /// `sensorStart` (the caller calls sensor_start() last, e.g. after the DCA1000's RECORD_START).
  /// Stops at the first line the radar does not take with `Done` (an `Ignored: …` counts as not
  /// taken, except for sensorStop); the error's `where` is "<cfg_name>:<line>" and its message
  /// quotes the radar's answer. Errors: invalid_config (a line over max_cli_line); device (the
  /// radar's refusal, or any error of command(), with the cfg line as `where`).
  result<void> send_config(std::string_view cfg_text, const std::string& cfg_name);

  /// `sensorStart`: Done (or "Ignored: Sensor is already started") is success. Errors: device.
  result<void> sensor_start();
  /// `sensorStop`: Done (or "Ignored: Sensor is already stopped") is success. Errors: device.
  result<void> sensor_stop();

  /// Closes the port; idempotent. Later calls fail with a device error.
  void close() noexcept;
  bool is_open() const noexcept;
  /// The device path the session was opened on.
  const std::string& device() const noexcept;

 private:
  struct impl;
  explicit radar_cli(std::unique_ptr<impl> p);
  std::unique_ptr<impl> impl_;
};

/// "the radar answered `Error -1` to `chirpCfg …`: Error: Invalid usage of the CLI command" and
/// the like: one sentence for a reply that is not a plain Done.
std::string describe_reply(const cli_reply& reply);

}  // namespace llmaterial::ingest
