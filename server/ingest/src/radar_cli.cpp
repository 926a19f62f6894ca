#include "llmaterial/ingest/radar_cli.hpp"

#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <boost/asio/io_context.hpp>
#include <boost/asio/serial_port.hpp>
#include <cerrno>
#include <cstring>
#include <utility>

namespace llmaterial::ingest {

using pipeline::error_kind;
using pipeline::fail;
using clock_type = std::chrono::steady_clock;

namespace {

// A radar that prints this much without a prompt is not the CLI we expect (or is stuck in a loop);
// the bound keeps a chattering port from growing a reply without limit.
constexpr std::size_t max_reply_bytes = 64 * 1024;

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\0'; }

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

// The firmware splits on single spaces; tabs or runs of spaces in a hand-edited cfg would become
// empty or odd tokens there, so the line sent (and its expected echo) is the normalised one.
std::string collapse_whitespace(std::string_view s) {
  std::string out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && is_space(s[i])) ++i;
    std::size_t j = i;
    while (j < s.size() && !is_space(s[j])) ++j;
    if (j > i) {
      if (!out.empty()) out += ' ';
      out.append(s.substr(i, j - i));
    }
    i = j;
  }
  return out;
}

std::string first_word(std::string_view line) {
  line = trim(line);
  auto end = line.find_first_of(" \t");
  return std::string(line.substr(0, end));
}

std::string seconds_text(std::chrono::milliseconds d) {
  auto ms = d.count();
  if (ms % 1000 == 0) return std::to_string(ms / 1000) + " s";
  if (ms < 1000) return std::to_string(ms) + " ms";
  return std::to_string(ms / 1000) + "." + std::to_string((ms % 1000) / 100) + " s";
}

bool starts_with(std::string_view s, std::string_view p) { return s.substr(0, p.size()) == p; }

// "Error -1" (the status line), as opposed to "Error: …" (an explanation).
bool parse_error_code(std::string_view line, int& code) {
  if (!starts_with(line, "Error ")) return false;
  std::string_view rest = trim(line.substr(6));
  if (rest.empty()) return false;
  std::size_t i = (rest[0] == '-' || rest[0] == '+') ? 1 : 0;
  if (i == rest.size()) return false;
  for (std::size_t k = i; k < rest.size(); ++k)
    if (rest[k] < '0' || rest[k] > '9') return false;
  code = std::stoi(std::string(rest));
  return true;
}

constexpr std::string_view not_recognized_text = "is not recognized as a CLI command";

}  // namespace

// ---------------------------------------------------------------------------------------------
// cli_reply_parser

cli_reply_parser::cli_reply_parser(std::string command, std::string prompt)
    : command_(std::move(command)), prompt_(std::move(prompt)) {}

void cli_reply_parser::end_line() {
  std::string_view line = trim(partial_);
  if (!line.empty()) {
    if (!echoed_ && !command_.empty() && lines_.empty() && line == command_) {
      echoed_ = true;
    } else {
      lines_.emplace_back(line);
    }
  }
  partial_.clear();
}

std::size_t cli_reply_parser::feed(std::string_view bytes) {
  if (complete_) return 0;
  std::size_t used = 0;
  for (char c : bytes) {
    ++used;
    ++bytes_seen_;
    tail_ += (c == '\n' || c == '\r') ? std::string("⏎") : std::string(1, c);
    if (tail_.size() > 400) {
      // Keep the last ~200 bytes, cut at a UTF-8 boundary.
      std::size_t cut = tail_.size() - 200;
      while (cut < tail_.size() && (static_cast<unsigned char>(tail_[cut]) & 0xC0) == 0x80) ++cut;
      tail_.erase(0, cut);
      tail_cut_ = true;
    }
    if (c == '\r' || c == '\n') {
      end_line();
      continue;
    }
    partial_ += c;
    if (!prompt_.empty() && partial_.size() >= prompt_.size() &&
        std::string_view(partial_).substr(partial_.size() - prompt_.size()) == prompt_) {
      partial_.resize(partial_.size() - prompt_.size());
      end_line();
      complete_ = true;
      break;
    }
  }
  return used;
}

cli_reply cli_reply_parser::reply() const {
  cli_reply r;
  r.command = command_;
  r.lines = lines_;
  r.echoed = echoed_;
  bool any_error = false, not_recognized = false, done = false, skipped = false;
  for (const auto& l : lines_) {
    int code = 0;
    if (parse_error_code(l, code)) r.error_code = code;
    if (starts_with(l, "Error")) any_error = true;
    if (l.find(not_recognized_text) != std::string::npos) not_recognized = true;
    if (l == "Done") done = true;
    if (l == "Skipped") skipped = true;
    if (starts_with(l, "Ignored")) r.ignored = true;
  }
  // Formats.md §4.2: any Error line is a failure, even next to a Done.
  if (any_error) r.status = reply_status::error;
  else if (not_recognized) r.status = reply_status::not_recognized;
  else if (done) r.status = reply_status::done;
  else if (skipped) r.status = reply_status::skipped;
  return r;
}

std::string cli_reply_parser::tail() const { return tail_cut_ ? "…" + tail_ : tail_; }

std::string describe_reply(const cli_reply& reply) {
  const std::string quoted_cmd = "`" + reply.command + "`";
  auto join_except = [&](const std::string& skip) {
    std::string out;
    for (const auto& l : reply.lines) {
      if (l == skip) continue;
      if (!out.empty()) out += "; ";
      out += l;
    }
    return out;
  };
  switch (reply.status) {
    case reply_status::error: {
      std::string status_line;
      for (const auto& l : reply.lines) {
        int code = 0;
        if (parse_error_code(l, code)) status_line = l;
      }
      if (status_line.empty()) {
        for (const auto& l : reply.lines)
          if (starts_with(l, "Error")) {
            status_line = l;
            break;
          }
      }
      std::string rest = join_except(status_line);
      return "the radar answered `" + status_line + "` to " + quoted_cmd + (rest.empty() ? "" : ": " + rest);
    }
    case reply_status::not_recognized: {
      std::string line;
      for (const auto& l : reply.lines)
        if (l.find(not_recognized_text) != std::string::npos) line = l;
      return "the radar answered `" + line + "` to " + quoted_cmd +
             " — the firmware on the board has no such command: is it the mmWave SDK 3.x demo this cfg "
             "was written for? (garbled command names mean lines were sent faster than it reads them)";
    }
    case reply_status::skipped:
      return "the radar skipped " + quoted_cmd + " (it answered `Skipped`, as it does to a `%` comment)";
    case reply_status::none: {
      std::string all = join_except({});
      return "the radar answered " + quoted_cmd + " with neither Done nor Error" +
             (all.empty() ? " (an empty answer)" : ": " + all);
    }
    case reply_status::done: {
      if (!reply.ignored) return "the radar answered `Done` to " + quoted_cmd;
      std::string ignored;
      for (const auto& l : reply.lines)
        if (starts_with(l, "Ignored")) ignored = l;
      std::string hint = ignored.find("after sensor has started") != std::string::npos
                             ? " — the sensor is running: send sensorStop first"
                             : "";
      return "the radar did not apply " + quoted_cmd + ": it answered `" + ignored + "`" + hint;
    }
  }
  return "the radar answered " + quoted_cmd;
}

// ---------------------------------------------------------------------------------------------
// radar_cli

struct radar_cli::impl {
  radar_cli_options options;
  boost::asio::io_context io;  // only to own the serial_port; I/O is poll(2) on its descriptor
  boost::asio::serial_port port{io};
  std::string gone;            // why the port went away, once it has
  bool lost_sync = false;      // a command timed out: its answer may still come, so resync first

  int fd() { return port.native_handle(); }

  void close_port() noexcept {
    boost::system::error_code ec;
    if (port.is_open()) port.close(ec);
  }

  tl::unexpected<pipeline::error> went_away(const std::string& why, const std::string& context) {
    gone = why;
    close_port();
    return fail(error_kind::device, "the serial port " + options.device + " went away (" + why + ") " + context +
                                        " — is the USB cable still plugged in and the board powered? Open the "
                                        "port again once it is back");
  }

  tl::unexpected<pipeline::error> closed_error() const {
    if (!gone.empty())
      return fail(error_kind::device, "the serial port " + options.device + " went away earlier (" + gone +
                                          "); open it again once it is back");
    return fail(error_kind::device, "the radar CLI session on " + options.device + " is closed");
  }

  // Reads what is there, waiting until `deadline` at most. 0 = nothing came before the deadline.
  result<std::size_t> read_some(char* buf, std::size_t n, clock_type::time_point deadline,
                                const std::string& context) {
    for (;;) {
      auto left = std::chrono::ceil<std::chrono::milliseconds>(deadline - clock_type::now()).count();
      pollfd p{fd(), POLLIN, 0};
      int r = ::poll(&p, 1, static_cast<int>(std::max<long long>(0, left)));
      if (r < 0) {
        if (errno == EINTR) continue;
        return went_away(std::strerror(errno), context);
      }
      if (r == 0) {
        if (left <= 0) return 0;
        continue;  // poll rounds down; wait out the rest
      }
      if (p.revents & POLLNVAL) return went_away("the descriptor is no longer valid", context);
      ssize_t got = ::read(fd(), buf, n);
      if (got > 0) return static_cast<std::size_t>(got);
      if (got == 0) return went_away("end of file: the device was hung up", context);
      if (errno == EAGAIN || errno == EINTR) continue;
      return went_away(std::strerror(errno), context);
    }
  }

  result<void> write_all(std::string_view bytes, clock_type::time_point deadline, const std::string& context) {
    while (!bytes.empty()) {
      ssize_t put = ::write(fd(), bytes.data(), bytes.size());
      if (put > 0) {
        bytes.remove_prefix(static_cast<std::size_t>(put));
        continue;
      }
      if (put < 0 && errno == EINTR) continue;
      if (put < 0 && errno != EAGAIN) return went_away(std::strerror(errno), context);
      auto left = std::chrono::ceil<std::chrono::milliseconds>(deadline - clock_type::now()).count();
      if (left <= 0)
        return fail(error_kind::device, "the radar on " + options.device + " does not take input " + context +
                                            " (the port's output is blocked) — reset or power-cycle the board");
      pollfd p{fd(), POLLOUT, 0};
      if (::poll(&p, 1, static_cast<int>(left)) < 0 && errno != EINTR) return went_away(std::strerror(errno), context);
      if (p.revents & (POLLERR | POLLHUP | POLLNVAL)) return went_away("hung up", context);
    }
    return {};
  }

  // Throws away what arrived since the last prompt (a late answer to a command that timed out, a
  // reboot banner), so that it is not taken for the answer to the next command.
  result<void> drain(const std::string& context) {
    char buf[512];
    std::size_t total = 0;
    while (total < max_reply_bytes) {
      auto n = read_some(buf, sizeof buf, clock_type::now(), context);
      if (!n) return tl::unexpected(n.error());
      if (*n == 0) break;
      total += *n;
    }
    return {};
  }

  // The answer to `cmd` (already written) up to its prompt.
  result<cli_reply> await_reply(const std::string& cmd, clock_type::time_point deadline,
                                std::chrono::milliseconds timeout, const std::string& context) {
    cli_reply_parser parser(cmd, options.prompt);
    char buf[512];
    while (!parser.complete()) {
      auto n = read_some(buf, sizeof buf, deadline, context);
      if (!n) return tl::unexpected(n.error());
      if (*n == 0) {
        std::string got = parser.bytes_seen() == 0 ? " (nothing came back)"
                                                   : " (it sent `" + parser.tail() + "` and no prompt)";
        return fail(error_kind::device, "no prompt from the radar on " + options.device + " within " +
                                            seconds_text(timeout) + " " + context + got +
                                            " — it has stopped answering: reset or power-cycle the board and "
                                            "start again");
      }
      parser.feed(std::string_view(buf, *n));
      if (parser.bytes_seen() > max_reply_bytes && !parser.complete())
        return fail(error_kind::device, "the radar on " + options.device + " sent more than 64 KiB " + context +
                                            " without a prompt (last: `" + parser.tail() +
                                            "`) — is this the CLI port and not the data port?");
    }
    return parser.reply();
  }

  // Sends an empty line and waits until the radar sits at its prompt: the first prompt, then
  // settle_time of silence (a board that was booting prints its banner's prompt and then the one
  // answering our line; a late answer to a timed-out command is followed by ours).
  result<void> sync(const std::string& context, const std::string& hint) {
    const auto start = clock_type::now();
    const auto deadline = start + options.prompt_timeout;
    if (auto w = write_all("\n", deadline, context); !w) return tl::unexpected(w.error());
    cli_reply_parser parser("", options.prompt);
    std::size_t total = 0;
    char buf[512];
    for (;;) {
      const bool at_prompt = parser.complete();
      auto until = at_prompt ? clock_type::now() + options.settle_time : deadline;
      auto n = read_some(buf, sizeof buf, until, context);
      if (!n) return tl::unexpected(n.error());
      if (*n == 0) {
        if (at_prompt) return {};
        std::string got = total == 0 ? " (nothing came back)" : " (it sent `" + parser.tail() + "` and no prompt)";
        return fail(error_kind::device, "no prompt from the radar on " + options.device + " within " +
                                            seconds_text(options.prompt_timeout) + " " + context + got + hint);
      }
      total += *n;
      std::string_view rest(buf, *n);
      while (!rest.empty()) {
        if (parser.complete()) parser = cli_reply_parser("", options.prompt);
        rest.remove_prefix(parser.feed(rest));
      }
      // Still printing prompts after twice the timeout: take the last one rather than wait forever.
      if (parser.complete() && clock_type::now() > start + 2 * options.prompt_timeout) return {};
      if (total > max_reply_bytes && !parser.complete())
        return fail(error_kind::device, options.device + " sends a stream of bytes but never the prompt `" +
                                            options.prompt + "` — is this the CLI port and not the data port?");
    }
  }
};

radar_cli::radar_cli(std::unique_ptr<impl> p) : impl_(std::move(p)) {}
radar_cli::radar_cli(radar_cli&&) noexcept = default;
radar_cli& radar_cli::operator=(radar_cli&&) noexcept = default;
radar_cli::~radar_cli() { close(); }

result<radar_cli> radar_cli::open(const radar_cli_options& options) {
  if (options.device.empty())
    return fail(error_kind::invalid_argument, "no serial device given for the radar's CLI port (e.g. /dev/ttyACM0)");
  if (options.prompt.empty()) return fail(error_kind::invalid_argument, "the radar CLI prompt must not be empty");
  auto p = std::make_unique<impl>();
  p->options = options;
  const std::string& dev = options.device;
  boost::system::error_code ec;
  p->port.open(dev, ec);
  if (ec) {
    std::string hint;
    if (ec == boost::system::errc::no_such_file_or_directory)
      hint = " — is the board plugged in? (ls /dev/ttyACM* /dev/ttyUSB*)";
    else if (ec == boost::system::errc::permission_denied)
      hint = " — add the user to the dialout group (sudo usermod -aG dialout $USER, then log in again)";
    else if (ec == boost::system::errc::device_or_resource_busy)
      hint = " — another program (a terminal, mmWave Studio, a visualizer) holds the port";
    return fail(error_kind::device, "cannot open the radar's CLI port " + dev + ": " + ec.message() + hint);
  }
  using sp = boost::asio::serial_port_base;
  p->port.set_option(sp::baud_rate(options.baud), ec);
  if (!ec) p->port.set_option(sp::character_size(8), ec);
  if (!ec) p->port.set_option(sp::parity(sp::parity::none), ec);
  if (!ec) p->port.set_option(sp::stop_bits(sp::stop_bits::one), ec);
  if (!ec) p->port.set_option(sp::flow_control(sp::flow_control::none), ec);
  if (ec)
    return fail(error_kind::device, dev + " does not take the serial settings " + std::to_string(options.baud) +
                                        " 8N1 (" + ec.message() + ") — is it a serial port?");
  // Whatever the radar printed before we were listening (a boot banner, an old answer) is stale.
  ::tcflush(p->fd(), TCIOFLUSH);

  if (auto synced = p->sync("after an empty line",
                            " — is this the CLI (Enhanced/Application) port, and is the board running the mmWave "
                            "SDK demo (SOP jumpers in functional mode)?");
      !synced)
    return tl::unexpected(synced.error());
  return radar_cli(std::move(p));
}

result<cli_reply> radar_cli::command(std::string_view line) {
  if (!is_open()) {
    if (!impl_) return fail(error_kind::device, "the radar CLI session was moved from");
    return impl_->closed_error();
  }
  std::string cmd = collapse_whitespace(line);
  if (cmd.empty()) return fail(error_kind::invalid_argument, "an empty line is not a radar command");
  if (cmd.find_first_of("\r\n") != std::string::npos)
    return fail(error_kind::invalid_argument, "a radar command is one line: `" + cmd + "` holds a line end");
  if (cmd.size() > max_cli_line)
    return fail(error_kind::invalid_argument, "the command `" + cmd.substr(0, 40) + "…` is " +
                                                  std::to_string(cmd.size()) + " characters; the radar reads at most " +
                                                  std::to_string(max_cli_line) + " per line");
  const std::string context = "after `" + cmd + "`";
  if (impl_->lost_sync) {
    // The last command timed out; its answer may arrive now and must not pass for this one's.
    if (auto synced = impl_->sync("after an empty line (resynchronising before `" + cmd + "`)",
                                  " — it has stopped answering: reset or power-cycle the board and start again");
        !synced)
      return tl::unexpected(synced.error());
    impl_->lost_sync = false;
  }
  if (auto d = impl_->drain(context); !d) return tl::unexpected(d.error());
  auto timeout = impl_->options.command_timeout;
  auto deadline = clock_type::now() + timeout;
  // LF alone: a CR LF pair would reach the firmware as two line ends and earn a second prompt.
  if (auto w = impl_->write_all(cmd + "\n", deadline, context); !w) return tl::unexpected(w.error());
  auto reply = impl_->await_reply(cmd, deadline, timeout, context);
  if (!reply && impl_->port.is_open()) impl_->lost_sync = true;
  return reply;
}

result<void> radar_cli::send_config(std::string_view cfg_text, const std::string& cfg_name) {
  std::size_t line_no = 0;
  std::size_t pos = 0;
  while (pos <= cfg_text.size()) {
    auto nl = cfg_text.find('\n', pos);
    std::string_view raw = cfg_text.substr(pos, nl == std::string_view::npos ? std::string_view::npos : nl - pos);
    pos = nl == std::string_view::npos ? cfg_text.size() + 1 : nl + 1;
    ++line_no;
    // CRLF files, and the odd lone CR, are line ends too.
    std::string text(raw);
    std::replace(text.begin(), text.end(), '\r', ' ');
    std::string cmd = collapse_whitespace(text);
    if (cmd.empty() || cmd[0] == '%') continue;
    if (first_word(cmd) == "sensorStart") continue;  // the caller sends it last (sensor_start)
    const std::string where = cfg_name + ":" + std::to_string(line_no);
    if (cmd.size() > max_cli_line)
      return fail(error_kind::invalid_config,
                  "the line is " + std::to_string(cmd.size()) + " characters; the radar's CLI reads at most " +
                      std::to_string(max_cli_line) + " per line",
                  where);
    auto r = command(cmd);
    if (!r) return fail(r.error().kind, r.error().message, where);
    bool ok = r->status == reply_status::done && (!r->ignored || first_word(cmd) == "sensorStop");
    if (!ok) return fail(error_kind::device, describe_reply(*r), where);
  }
  return {};
}

namespace {
result<void> expect_done(result<cli_reply> r) {
  if (!r) return tl::unexpected(r.error());
  // "Ignored: Sensor is already started/stopped" is Done: the sensor is where the caller wants it.
  if (r->status != reply_status::done) return fail(error_kind::device, describe_reply(*r));
  return {};
}
}  // namespace

result<void> radar_cli::sensor_start() { return expect_done(command("sensorStart")); }
result<void> radar_cli::sensor_stop() { return expect_done(command("sensorStop")); }

void radar_cli::close() noexcept {
  if (impl_) impl_->close_port();
}

bool radar_cli::is_open() const noexcept { return impl_ && impl_->port.is_open(); }

const std::string& radar_cli::device() const noexcept {
  static const std::string none;
  return impl_ ? impl_->options.device : none;
}

}  // namespace llmaterial::ingest
