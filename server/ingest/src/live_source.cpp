#include "llmaterial/ingest/live_source.hpp"

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/ingest/radar_cli.hpp"
#include "llmaterial/pipeline/capture_source.hpp"
#include "llmaterial/pipeline/files.hpp"

namespace llmaterial::ingest {

using pipeline::error_kind;
using clock_type = std::chrono::steady_clock;
namespace fs = std::filesystem;

std::string_view to_string(source_state s) noexcept {
  switch (s) {
    case source_state::starting: return "starting";
    case source_state::configuring: return "configuring";
    case source_state::streaming: return "streaming";
    case source_state::stopped: return "stopped";
    case source_state::error: return "error";
  }
  return "error";
}

namespace {

constexpr std::size_t max_warnings = 20;

/// What both kinds of source share: the status under a mutex, the stop flag, the thread, fps.
class source_base : public live_source {
 public:
  source_base(frame_callback on_frame, state_callback on_state)
      : on_frame_(std::move(on_frame)), on_state_(std::move(on_state)) {}
  ~source_base() override {
    stop();
    join();
  }
  void stop() override {
    stop_ = true;
    cv_.notify_all();
    interrupt();
  }
  void join() override {
    if (thread_.joinable() && thread_.get_id() != std::this_thread::get_id()) thread_.join();
  }
  source_status status() const override {
    std::lock_guard lk(mu_);
    source_status s = st_;
    s.fps = fps_locked(clock_type::now());
    return s;
  }

 protected:
  virtual void interrupt() {}
  void launch(std::function<void()> body) { thread_ = std::thread(std::move(body)); }
  void set_state(source_state s, std::string error = {}) {
    {
      std::lock_guard lk(mu_);
      st_.state = s;
      st_.error = std::move(error);
    }
    if (on_state_) on_state_(s);
  }
  void warn(std::string w) {
    std::lock_guard lk(mu_);
    if (st_.warnings.size() >= max_warnings) st_.warnings.erase(st_.warnings.begin());
    st_.warnings.push_back(std::move(w));
  }
  void hand_on(std::uint64_t number, std::span<const std::byte> bytes, std::uint64_t lost) {
    const auto now = clock_type::now();
    {
      std::lock_guard lk(mu_);
      arrivals_.push_back(now);
      while (arrivals_.size() > 256) arrivals_.pop_front();
    }
    if (on_frame_) on_frame_(source_frame{number, bytes, lost, now});
  }
  template <class F>
  void with_status(F&& f) {
    std::lock_guard lk(mu_);
    f(st_);
  }
  /// Sleeps until `t` or stop(); false when stopped.
  bool sleep_until(clock_type::time_point t) {
    std::unique_lock lk(wait_mu_);
    return !cv_.wait_until(lk, t, [this] { return stop_.load(); });
  }
  bool stopping() const { return stop_; }

 private:
  double fps_locked(clock_type::time_point now) const {
    // Frames over the last 2 s (or since the first one), as frames per second.
    const auto horizon = now - std::chrono::seconds(2);
    std::size_t n = 0;
    clock_type::time_point first{};
    for (auto it = arrivals_.rbegin(); it != arrivals_.rend() && *it >= horizon; ++it) {
      ++n;
      first = *it;
    }
    if (n < 2) return 0;
    const double span = std::chrono::duration<double>(now - first).count();
    return span > 0 ? static_cast<double>(n - 1) / std::max(span, 1e-3) : 0;
  }

  frame_callback on_frame_;
  state_callback on_state_;
  mutable std::mutex mu_;
  source_status st_;
  std::deque<clock_type::time_point> arrivals_;
  std::atomic<bool> stop_{false};
  std::mutex wait_mu_;
  std::condition_variable cv_;
  std::thread thread_;
};

// ---- DCA1000 -----------------------------------------------------------------------------

class dca1000_source final : public source_base {
 public:
  dca1000_source(dca1000_source_options o, frame_callback f, state_callback s)
      : source_base(std::move(f), std::move(s)), o_(std::move(o)) {
    o_.assembler.frame_bytes = o_.frame_bytes;
    launch([this] { run(); });
  }
  ~dca1000_source() override {
    stop();
    join();
  }

 private:
  void interrupt() override {
    std::lock_guard lk(rx_mu_);
    if (rx_) rx_->interrupt();
  }

  void fail(const pipeline::error& e) { set_state(source_state::error, e.text()); }

  void sync_counters(const stream_assembler& a) {
    with_status([&](source_status& st) { st.counters = a.counters(); });
  }

  void run() {
    set_state(source_state::starting);
    auto ctl = dca1000_control::open(o_.address, o_.control);
    if (!ctl) return fail(ctl.error());
    auto rx = dca1000_receiver::open(o_.address, o_.receiver);
    if (!rx) return fail(rx.error());
    if (!rx->warning().empty()) warn(rx->warning());
    with_status([&](source_status& st) { st.receive_buffer_bytes = rx->receive_buffer_bytes(); });
    {
      std::lock_guard lk(rx_mu_);
      rx_ = &*rx;
    }
    struct clear_rx {
      dca1000_source* self;
      ~clear_rx() {
        std::lock_guard lk(self->rx_mu_);
        self->rx_ = nullptr;
      }
    } guard{this};
    if (stopping()) return set_state(source_state::stopped);

    set_state(source_state::configuring);
    auto version = ctl->connect();
    if (!version) return fail(version.error());
    with_status([&](source_status& st) { st.fpga_version = *version; });
    if (auto r = ctl->configure(o_.fpga, o_.packets); !r) return fail(r.error());
    if (o_.radar.configure)
      if (auto r = o_.radar.configure(); !r) return fail(r.error());
    // RECORD_START before sensorStart, so that stream offset 0 is the first sample of frame 0.
    if (auto r = ctl->record_start(); !r) return fail(r.error());
    if (o_.radar.start) {
      if (auto r = o_.radar.start(); !r) {
        (void)ctl->record_stop();
        return fail(r.error());
      }
    }
    set_state(source_state::streaming);

    stream_assembler a(o_.assembler);
    const frame_sink sink = [this](const frame_view& f) { hand_on(f.number, f.bytes, f.lost_bytes); };
    auto last_data = clock_type::now();
    bool quiet_warned = false;
    while (!stopping()) {
      const std::size_t n = rx->receive_for(std::chrono::milliseconds(50), a, sink);
      sync_counters(a);
      const auto now = clock_type::now();
      if (n > 0) {
        last_data = now;
        quiet_warned = false;
      } else if (!quiet_warned && now - last_data > o_.quiet_warning) {
        quiet_warned = true;
        warn("no data from the DCA1000 for " + std::to_string(o_.quiet_warning.count() / 1000.0).substr(0, 3) +
             " s while recording — is the radar started (sensorStart) and its LVDS cable seated?");
      }
      for (std::uint16_t e : ctl->system_errors())
        if (e != dca1000::system_error_record_completed) warn("the DCA1000 reported: " + dca1000::describe_system_error(e));
    }
    // Stop: the radar first, then the recording, then the short final packet's grace.
    if (o_.radar.stop)
      if (auto r = o_.radar.stop(); !r) warn("stopping the radar: " + r.error().text());
    if (auto r = ctl->record_stop(); !r) warn("RECORD_STOP: " + r.error().text());
    const auto grace_end = clock_type::now() + o_.stop_grace;
    while (clock_type::now() < grace_end) {
      if (!a.has_open_frames()) break;  // nothing outstanding: no need to wait for a final packet
      rx->receive_for(std::chrono::milliseconds(20), a, sink);
    }
    a.finish(sink);
    sync_counters(a);
    set_state(source_state::stopped);
  }

  dca1000_source_options o_;
  std::mutex rx_mu_;
  dca1000_receiver* rx_ = nullptr;
};

// ---- replay ------------------------------------------------------------------------------

class replay_source final : public source_base {
 public:
  replay_source(replay_options o, std::vector<fs::path> files, frame_callback f, state_callback s)
      : source_base(std::move(f), std::move(s)), o_(std::move(o)), files_(std::move(files)) {
    launch([this] { run(); });
  }
  ~replay_source() override {
    stop();
    join();
  }

 private:
  void run() {
    set_state(source_state::starting);
    const double period = o_.frame_period_s / o_.speed;
    const auto step = std::chrono::duration_cast<clock_type::duration>(std::chrono::duration<double>(std::max(0.0, period)));
    std::uint64_t number = 0;
    auto due = clock_type::now();
    bool first = true, first_pass = true;
    do {
      for (const auto& file : files_) {
        // Frame by frame from the file (one frame in memory), as analyze reads captures.
        auto cap = pipeline::read_capture(file);
        if (!cap) return set_state(source_state::error, cap.error().text());
        auto opened = pipeline::open_capture(*cap, o_.cfg, {});
        if (!opened) return set_state(source_state::error, opened.error().text());
        auto& src = *opened->frames;
        const std::size_t frames = src.frames();
        if (first_pass)  // a looping replay says it once, not every loop
          for (const auto& w : opened->report.warnings) warn(file.string() + ": " + w);
        if (first) {
          set_state(source_state::streaming);
          first = false;
        }
        for (std::size_t f = 0; f < frames; ++f) {
          if (!sleep_until(due)) return finish();
          auto got = src.frame(f);
          if (!got) return set_state(source_state::error, file.string() + ": frame " + std::to_string(f) + ": " + got.error().message);
          const std::span<const std::byte> frame = *got;
          with_status([&](source_status& st) {
            ++st.counters.packets;  // a replayed frame counts as one "packet" of its bytes
            st.counters.bytes += frame.size();
            ++st.counters.frames;
          });
          hand_on(number++, frame, 0);
          due += step;
          // A consumer slower than the period: do not try to catch up with a burst.
          if (clock_type::now() > due + 10 * step) due = clock_type::now();
        }
      }
      with_status([](source_status& st) { ++st.replayed_loops; });
      first_pass = false;
    } while (o_.loop && !stopping());
    finish();
  }
  void finish() { set_state(source_state::stopped); }

  replay_options o_;
  std::vector<fs::path> files_;
};

bool is_continuation(const fs::path& p) {
  // X_Raw_1.bin, X_Raw_2.bin, … are read with X_Raw_0.bin, never on their own.
  const std::string n = p.filename().string();
  const auto at = n.rfind("_Raw_");
  if (at == std::string::npos || p.extension() != ".bin") return false;
  const std::string idx = n.substr(at + 5, n.size() - at - 5 - 4);
  return !idx.empty() && idx != "0" && std::all_of(idx.begin(), idx.end(), [](char c) { return c >= '0' && c <= '9'; });
}

}  // namespace

radar_hooks serial_radar_hooks(const std::string& device, std::string cfg_text, std::string cfg_name) {
  auto cli = std::make_shared<std::optional<radar_cli>>();
  radar_cli_options ro;
  ro.device = device;
  radar_hooks h;
  h.configure = [cli, ro, text = std::move(cfg_text), name = std::move(cfg_name)]() -> pipeline::result<void> {
    auto c = radar_cli::open(ro);
    if (!c) return tl::unexpected(c.error());
    *cli = std::move(*c);
    return (*cli)->send_config(text, name);
  };
  h.start = [cli]() -> pipeline::result<void> {
    if (!*cli) return pipeline::fail(error_kind::internal, "the radar CLI is not open");
    return (*cli)->sensor_start();
  };
  h.stop = [cli]() -> pipeline::result<void> {
    if (!*cli) return {};
    auto r = (*cli)->sensor_stop();
    (*cli)->close();
    return r;
  };
  return h;
}

std::unique_ptr<live_source> start_dca1000_source(dca1000_source_options options, frame_callback on_frame,
                                                  state_callback on_state) {
  return std::make_unique<dca1000_source>(std::move(options), std::move(on_frame), std::move(on_state));
}

pipeline::result<std::vector<fs::path>> replay_files(const fs::path& path) {
  std::error_code ec;
  const auto st = fs::status(path, ec);
  if (ec || !fs::exists(st)) return pipeline::fail(error_kind::not_found, "no such capture file or folder on the daemon's host", path.string());
  if (!fs::is_directory(st)) return std::vector<fs::path>{path};
  std::vector<fs::path> out;
  for (fs::directory_iterator it(path, ec), end; !ec && it != end; it.increment(ec)) {
    if (!it->is_regular_file(ec) || it->path().extension() != ".bin" || is_continuation(it->path())) continue;
    out.push_back(it->path());
  }
  if (ec) return pipeline::fail(error_kind::io, "cannot list the folder: " + ec.message(), path.string());
  if (out.empty()) return pipeline::fail(error_kind::invalid_argument, "the folder holds no .bin capture", path.string());
  std::sort(out.begin(), out.end());
  return out;
}

std::unique_ptr<live_source> start_replay_source(replay_options options, frame_callback on_frame, state_callback on_state) {
  auto files = replay_files(options.capture);
  if (!(options.speed > 0)) options.speed = 1;
  if (!files) {
    // The source still exists, in state error, so that GET /sources/{id} can say why.
    struct failed final : live_source {
      source_status st;
      void stop() override {}
      void join() override {}
      source_status status() const override { return st; }
    };
    auto f = std::make_unique<failed>();
    f->st.state = source_state::error;
    f->st.error = files.error().text();
    if (on_state) on_state(source_state::error);
    return f;
  }
  return std::make_unique<replay_source>(std::move(options), std::move(*files), std::move(on_frame), std::move(on_state));
}

}  // namespace llmaterial::ingest
