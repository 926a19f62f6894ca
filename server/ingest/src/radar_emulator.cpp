#include "llmaterial/ingest/radar_emulator.hpp"

#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <sys/eventfd.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <future>
#include <map>
#include <mutex>
#include <set>
#include <string_view>
#include <thread>

namespace llmaterial::ingest {

using pipeline::error_kind;
using pipeline::fail;
namespace fs = std::filesystem;

namespace {

struct command_spec {
  std::string_view name;
  int min_args, max_args;  // words after the name
  bool config;             // refused (Ignored) while the sensor runs
};

// SDK 3.5 xwr68xx demo + mmWave CLI extension; counts from formats.md §3.2 and the SDK's checks
// (argc includes the name there). compRangeBiasAndRxChanPhase: rangeBias + 3 TX × 4 RX (Re, Im).
constexpr command_spec commands[] = {
    {"sensorStop", 0, 0, false},
    {"sensorStart", 0, 1, false},
    {"flushCfg", 0, 0, true},
    {"dfeDataOutputMode", 1, 1, true},
    {"channelCfg", 3, 3, true},
    {"adcCfg", 2, 2, true},
    {"adcbufCfg", 5, 5, true},
    {"profileCfg", 14, 14, true},
    {"chirpCfg", 8, 8, true},
    {"frameCfg", 7, 7, true},
    {"advFrameCfg", 5, 5, true},
    {"subFrameCfg", 10, 10, true},
    {"lowPower", 2, 2, true},
    {"guiMonitor", 7, 7, true},
    {"cfarCfg", 9, 9, true},
    {"multiObjBeamForming", 3, 3, true},
    {"calibDcRangeSig", 5, 5, true},
    {"clutterRemoval", 2, 2, true},
    {"aoaFovCfg", 5, 5, true},
    {"cfarFovCfg", 4, 4, true},
    {"extendedMaxVelocity", 2, 2, true},
    {"bpmCfg", 4, 4, true},
    {"compRangeBiasAndRxChanPhase", 25, 25, true},
    {"measureRangeBiasAndRxChanPhase", 3, 3, true},
    {"CQRxSatMonitor", 5, 5, true},
    {"CQSigImgMonitor", 3, 3, true},
    {"analogMonitor", 2, 2, true},
    {"lvdsStreamCfg", 4, 4, true},
    {"calibData", 3, 3, true},
    {"configDataPort", 2, 2, true},
    {"queryDemoStatus", 0, 0, false},
    {"version", 0, 0, false},
    {"help", 0, 0, false},
};

const command_spec* find_command(std::string_view name) {
  for (const auto& c : commands)
    if (c.name == name) return &c;
  return nullptr;
}

// What sensorStart needs since the last flushCfg: the mmWave configuration always, the demo's
// mandatory list (mss_main.c's checks) on request.
const std::set<std::string> mmwave_required = {"channelCfg", "adcCfg",   "adcbufCfg",    "profileCfg",
                                               "chirpCfg",   "frameCfg", "lvdsStreamCfg"};
const std::set<std::string> demo_required = {
    "guiMonitor",  "cfarCfg",       "multiObjBeamForming", "calibDcRangeSig",
    "clutterRemoval", "aoaFovCfg",  "cfarFovCfg",          "extendedMaxVelocity",
    "bpmCfg",      "compRangeBiasAndRxChanPhase", "measureRangeBiasAndRxChanPhase", "analogMonitor"};

std::vector<std::string> split_words(std::string_view line) {
  std::vector<std::string> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && line[i] == ' ') ++i;
    std::size_t j = i;
    while (j < line.size() && line[j] != ' ') ++j;
    if (j > i) out.emplace_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

}  // namespace

struct radar_emulator::state {
  int master = -1, slave = -1, wake = -1;
  std::thread thread;
  bool fds_closed = false;  // once stop() or a disappearance closed them (thread-joined or emulator thread)

  mutable std::mutex mu;  // guards the block below
  std::vector<std::string> received;
  bool running = false;
  int starts = 0;
  bool silent = false;
  std::string silent_at;
  std::map<std::string, std::pair<int, std::string>> failures;
  std::chrono::milliseconds delay{0};
  bool disappear_now = false;
  std::string disappear_at;
  bool stop = false;

  // The emulator thread's own.
  std::string line;
  std::string out;
  bool booted = false;
  bool ever_started = false;
  std::set<std::string> configured;
};

radar_emulator::radar_emulator(radar_emulator_options options, int master, int slave, std::string device)
    : options_(std::move(options)), device_(std::move(device)), state_(std::make_unique<state>()) {
  state_->master = master;
  state_->slave = slave;
}

result<std::unique_ptr<radar_emulator>> radar_emulator::start(radar_emulator_options options) {
  int master = -1, slave = -1;
  if (::openpty(&master, &slave, nullptr, nullptr, nullptr) != 0)
    return fail(error_kind::io, std::string("cannot open a pseudo-terminal for the radar emulator: ") +
                                    std::strerror(errno));
  auto close_both = [&] {
    ::close(master);
    ::close(slave);
  };
  // The real CLI UART has no line discipline: raw, 8 bits, no local echo or CR/LF mapping.
  termios t{};
  ::tcgetattr(slave, &t);
  ::cfmakeraw(&t);
  ::cfsetispeed(&t, B115200);
  ::cfsetospeed(&t, B115200);
  ::tcsetattr(slave, TCSANOW, &t);
  ::fcntl(master, F_SETFL, ::fcntl(master, F_GETFL) | O_NONBLOCK);
  ::fcntl(master, F_SETFD, FD_CLOEXEC);
  ::fcntl(slave, F_SETFD, FD_CLOEXEC);
  char name[256] = {};
  if (::ttyname_r(slave, name, sizeof name) != 0) {
    close_both();
    return fail(error_kind::io, "cannot name the radar emulator's pseudo-terminal");
  }
  if (!options.link_path.empty()) {
    std::error_code ec;
    auto st = fs::symlink_status(options.link_path, ec);
    if (fs::is_symlink(st)) {
      fs::remove(options.link_path, ec);
    } else if (fs::exists(st)) {
      close_both();
      return fail(error_kind::invalid_argument,
                  "the radar emulator's link path " + options.link_path + " exists and is not a symlink; choose another path");
    }
    fs::create_symlink(name, options.link_path, ec);
    if (ec) {
      close_both();
      return fail(error_kind::io, "cannot make the symlink " + options.link_path + " → " + name + ": " + ec.message());
    }
  }
  int wake = ::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
  if (wake < 0) {
    close_both();
    return fail(error_kind::io, std::string("cannot create an eventfd for the radar emulator: ") + std::strerror(errno));
  }
  std::unique_ptr<radar_emulator> e(new radar_emulator(std::move(options), master, slave, name));
  e->state_->wake = wake;
  // The board has booted (banner and prompt written) by the time start() returns, so a client
  // that opens the port afterwards finds them as stale input, as on a real board.
  std::promise<void> booted;
  auto ready = booted.get_future();
  e->state_->thread = std::thread([p = e.get(), b = std::move(booted)]() mutable { p->run(b); });
  ready.wait();
  return e;
}

radar_emulator::~radar_emulator() { stop(); }

std::vector<std::string> radar_emulator::received() const {
  std::lock_guard lock(state_->mu);
  return state_->received;
}

bool radar_emulator::sensor_running() const {
  std::lock_guard lock(state_->mu);
  return state_->running;
}

int radar_emulator::sensor_starts() const {
  std::lock_guard lock(state_->mu);
  return state_->starts;
}

void radar_emulator::go_silent(std::string command) {
  std::lock_guard lock(state_->mu);
  if (command.empty()) state_->silent = true;
  else state_->silent_at = std::move(command);
}

void radar_emulator::fail_command(std::string command, int code, std::string explanation) {
  std::lock_guard lock(state_->mu);
  state_->failures[std::move(command)] = {code, std::move(explanation)};
}

void radar_emulator::delay_answers(std::chrono::milliseconds delay) {
  std::lock_guard lock(state_->mu);
  state_->delay = delay;
}

void radar_emulator::resume() {
  std::lock_guard lock(state_->mu);
  state_->silent = false;
  state_->silent_at.clear();
  state_->failures.clear();
  state_->delay = std::chrono::milliseconds{0};
  state_->disappear_at.clear();
}

namespace {
void signal_fd(int fd) {
  std::uint64_t one = 1;
  [[maybe_unused]] auto n = ::write(fd, &one, sizeof one);
}
}  // namespace

void radar_emulator::disappear(std::string command) {
  {
    std::lock_guard lock(state_->mu);
    if (!command.empty()) {
      state_->disappear_at = std::move(command);
      return;
    }
    state_->disappear_now = true;
  }
  signal_fd(state_->wake);
  if (state_->thread.joinable() && state_->thread.get_id() != std::this_thread::get_id()) state_->thread.join();
}

void radar_emulator::stop() {
  if (!state_) return;
  {
    std::lock_guard lock(state_->mu);
    state_->stop = true;
  }
  if (state_->wake >= 0) signal_fd(state_->wake);
  if (state_->thread.joinable() && state_->thread.get_id() != std::this_thread::get_id()) state_->thread.join();
  if (!state_->fds_closed) {
    ::close(state_->master);
    ::close(state_->slave);
    state_->fds_closed = true;
  }
  if (state_->wake >= 0) {
    ::close(state_->wake);
    state_->wake = -1;
  }
  if (!options_.link_path.empty()) {
    std::error_code ec;
    if (fs::is_symlink(fs::symlink_status(options_.link_path, ec)) && fs::read_symlink(options_.link_path, ec) == device_)
      fs::remove(options_.link_path, ec);
  }
}

void radar_emulator::run(std::promise<void>& booted) {
  state& s = *state_;

  auto emit = [&](std::string_view text) {
    for (char c : text) {
      if (c == '\n') s.out += options_.line_end;
      else s.out += c;
    }
  };
  auto abort_requested = [&] {
    std::lock_guard lock(s.mu);
    return s.stop || s.disappear_now;
  };
  // Writes what is pending; a client that does not read stalls us only until stop().
  auto flush = [&] {
    std::string_view rest = s.out;
    while (!rest.empty()) {
      ssize_t n = ::write(s.master, rest.data(), rest.size());
      if (n > 0) {
        rest.remove_prefix(static_cast<std::size_t>(n));
        continue;
      }
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && errno != EAGAIN) break;
      if (abort_requested()) break;
      pollfd p[2] = {{s.master, POLLOUT, 0}, {s.wake, POLLIN, 0}};
      ::poll(p, 2, 100);
    }
    s.out.clear();
  };
  auto vanish = [&] {
    flush();
    ::close(s.master);
    ::close(s.slave);
    s.fds_closed = true;
    std::error_code ec;
    if (!options_.link_path.empty() && fs::read_symlink(options_.link_path, ec) == device_)
      fs::remove(options_.link_path, ec);
  };
  auto prompt = [&] { s.out += options_.prompt; };
  auto boot = [&] {
    s.booted = true;
    emit("\n******************************************\n");
    emit("xWR68xx MMW Demo 03.05.00.04\n");
    emit("******************************************\n");
    prompt();
  };
  auto callback = [&](const std::function<void()>& f) {
    if (!f) return;
    flush();  // the echo is out before the callback runs
    f();
  };

  // Returns false when the emulator must vanish.
  auto process_line = [&](const std::string& line) -> bool {
    auto words = split_words(line);
    std::string word = words.empty() ? std::string() : words[0];
    std::chrono::milliseconds delay;
    {
      std::lock_guard lock(s.mu);
      if (!words.empty()) s.received.push_back(line);
      if (!s.disappear_at.empty() && word == s.disappear_at) return false;
      if (!s.silent_at.empty() && word == s.silent_at) s.silent = true;
      if (s.silent) return true;
      delay = s.delay;
    }
    if (delay.count() > 0) {
      // The echo goes out first; the wait ends early on stop() (the eventfd stays readable).
      flush();
      pollfd w{s.wake, POLLIN, 0};
      ::poll(&w, 1, static_cast<int>(delay.count()));
    }
    if (words.empty()) {
      prompt();
      return true;
    }
    if (word[0] == '%') {
      emit("Skipped\n");
      prompt();
      return true;
    }
    {
      std::unique_lock lock(s.mu);
      if (auto f = s.failures.find(word); f != s.failures.end()) {
        auto [code, explanation] = f->second;
        lock.unlock();
        if (!explanation.empty()) emit("Error: " + explanation + "\n");
        emit("Error " + std::to_string(code) + "\n");
        prompt();
        return true;
      }
    }
    const command_spec* spec = find_command(word);
    if (!spec) {
      emit("'" + word + "' is not recognized as a CLI command\n");
      prompt();
      return true;
    }
    int argc = static_cast<int>(words.size()) - 1;
    if (argc < spec->min_args || argc > spec->max_args) {
      emit("Error: Invalid usage of the CLI command\n");
      emit("Error -1\n");
      prompt();
      return true;
    }
    bool running;
    {
      std::lock_guard lock(s.mu);
      running = s.running;
    }
    if (spec->config && running) {
      emit("Ignored: This command is not allowed after sensor has started\n");
    } else if (word == "sensorStart") {
      if (running) {
        emit("Ignored: Sensor is already started\n");
      } else {
        std::string missing;
        auto check = [&](const std::set<std::string>& need) {
          for (const auto& n : need)
            if (!s.configured.count(n)) missing += (missing.empty() ? "" : ", ") + n;
        };
        bool restart_only = argc == 1 && words[1] == "0";
        if (!(restart_only && s.ever_started)) {
          check(mmwave_required);
          if (options_.require_demo_config) check(demo_required);
        }
        if (restart_only && !s.ever_started) missing = "a first full sensorStart";
        if (!missing.empty()) {
          emit("Error: Full configuration must be provided before sensor can be started the first time\n");
          emit("Error: missing " + missing + "\n");
          emit("Error -1\n");
          prompt();
          return true;
        }
        {
          std::lock_guard lock(s.mu);
          s.running = true;
          ++s.starts;
        }
        s.ever_started = true;
        callback(options_.on_sensor_start);
      }
    } else if (word == "sensorStop") {
      if (!running) {
        emit("Ignored: Sensor is already stopped\n");
      } else {
        {
          std::lock_guard lock(s.mu);
          s.running = false;
        }
        callback(options_.on_sensor_stop);
      }
    } else if (word == "flushCfg") {
      s.configured.clear();
    } else if (word == "version") {
      emit("Platform                : xWR68xx\n");
      emit("mmWave SDK Version      : 03.05.00.04\n");
      emit("Device Info             : IWR68XX (LLMaterial emulator)\n");
      emit("RF F/W Version          : 06.03.02.06.20.08.11\n");
      emit("mmWaveLink Version      : 01.02.06.06\n");
    } else if (word == "queryDemoStatus") {
      emit(std::string("Sensor State: ") + (running ? "1" : "0") + "\n");
      emit("Data port baud rate: 921600\n");
    } else if (word == "help") {
      for (const auto& c : commands) emit(std::string(c.name) + "\n");
    } else {
      s.configured.insert(word);
    }
    emit("Done\n");
    prompt();
    return true;
  };

  if (!options_.boot_on_first_input) boot();
  flush();
  booted.set_value();
  char buf[512];
  for (;;) {
    pollfd p[2] = {{s.master, POLLIN, 0}, {s.wake, POLLIN, 0}};
    int r = ::poll(p, 2, -1);
    if (r < 0) {
      if (errno == EINTR) continue;
      return;
    }
    if (p[1].revents & POLLIN) {
      std::uint64_t v;
      [[maybe_unused]] auto n = ::read(s.wake, &v, sizeof v);
      bool stop, gone;
      {
        std::lock_guard lock(s.mu);
        stop = s.stop;
        gone = s.disappear_now;
      }
      if (gone && !stop) {
        vanish();
        return;
      }
      if (stop) return;
    }
    if (!(p[0].revents & (POLLIN | POLLHUP | POLLERR))) continue;
    ssize_t n = ::read(s.master, buf, sizeof buf);
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
    if (n <= 0) {
      // EIO: no slave open — cannot happen while we hold one; do not spin if it does.
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      continue;
    }
    for (ssize_t i = 0; i < n; ++i) {
      char c = buf[i];
      bool silent;
      {
        std::lock_guard lock(s.mu);
        silent = s.silent;
      }
      if (!s.booted && !silent) boot();
      if (c == '\r' || c == '\n') {  // the SDK UART driver turns CR into LF; a read ends at LF
        if (options_.echo && !silent) emit("\n");
        std::string line;
        line.swap(s.line);
        if (!process_line(line)) {
          vanish();
          return;
        }
        continue;
      }
      if (options_.echo && !silent) s.out += c;
      s.line += c;
      if (s.line.size() >= 255) {  // the firmware's 256-byte read buffer is full: the read returns
        std::string line;
        line.swap(s.line);
        if (!process_line(line)) {
          vanish();
          return;
        }
      }
    }
    flush();
  }
}

}  // namespace llmaterial::ingest
