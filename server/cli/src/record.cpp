// `llmaterial record`: what DCA1000EVM_CLI_Record does, without mmWave Studio — configure the
// DCA1000 (and the radar over its CLI, with --serial-port), record, and write the header-less
// stream to a .bin file (raw lane layout, lost ranges zero-filled) with a loss report.
#include <CLI/CLI.hpp>

#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <mutex>
#include <thread>

#include <nlohmann/json.hpp>

#include "llmaterial/cli/commands.hpp"
#include "llmaterial/ingest/live_source.hpp"
#include "llmaterial/pipeline/files.hpp"

namespace llmaterial::cli {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }
}  // namespace

void add_record_options(CLI::App* cmd, record_cli& o) {
  cmd->add_option("--cfg", o.cfg, "radar .cfg (sent to the radar with --serial-port; always used for the frame size)")->required();
  cmd->add_option("--out", o.out, "capture file to write (.bin)")->required();
  cmd->add_option("--dca-ip", o.address.dca_ip, "DCA1000 address")->capture_default_str();
  cmd->add_option("--host-ip", o.address.host_ip, "this host's address on the DCA1000's network")->capture_default_str();
  cmd->add_option("--config-port", o.address.config_port, "DCA1000 config port")->capture_default_str();
  cmd->add_option("--data-port", o.address.data_port, "data port")->capture_default_str();
  cmd->add_option("--serial-port", o.serial_port, "the radar's CLI port (e.g. /dev/ttyACM0): send the cfg and sensorStart/sensorStop");
  cmd->add_option("--packet-delay-us", o.packet_delay_us, "DCA1000 inter-packet delay (5..500 µs)")->check(CLI::Range(5.0, 500.0))->capture_default_str();
  cmd->add_option("--frames", o.frames, "stop after this many frames")->check(CLI::Range(1, 100000000));
  cmd->add_option("--seconds", o.seconds, "stop after this many seconds")->check(CLI::Range(0.0, 1e7));
  cmd->add_option("--stop-grace-ms", o.stop_grace_ms, "wait this long after RECORD_STOP for the short final packet")->check(CLI::Range(0, 10000))->capture_default_str();
  cmd->add_flag("--json", o.json, "print the loss report as JSON");
}

int run_record(const record_cli& o) {
  auto cfg = pipeline::read_config(o.cfg);
  if (!cfg) return fail_with(cfg.error());
  auto cfg_text = pipeline::read_text_file(o.cfg);
  if (!cfg_text) return fail_line(cfg_text.error());
  const std::size_t frame_bytes = cfg->derived.bytes_per_frame;
  if (frame_bytes == 0) return fail_line(o.cfg + ": the cfg describes frames of 0 bytes");

  // Written to OUT.part and renamed at the end: a crash never leaves a file that looks complete.
  const fs::path part = fs::path(o.out).string() + ".part";
  std::ofstream out(part, std::ios::binary | std::ios::trunc);
  if (!out) return fail_line("cannot write " + part.string());
  std::mutex mu;
  std::uint64_t written_frames = 0, next_number = 0, zero_frames = 0;
  bool write_failed = false;
  std::vector<char> zeros(frame_bytes, 0);
  ingest::frame_callback on_frame = [&](const ingest::source_frame& f) {
    std::lock_guard lk(mu);
    if (o.frames > 0 && written_frames >= static_cast<std::uint64_t>(o.frames)) return;
    // Frames no datagram reached still take their place, zero-filled, so offsets stay true.
    while (next_number < f.number && (o.frames == 0 || written_frames < static_cast<std::uint64_t>(o.frames))) {
      out.write(zeros.data(), static_cast<std::streamsize>(zeros.size()));
      ++next_number;
      ++written_frames;
      ++zero_frames;
    }
    if (o.frames > 0 && written_frames >= static_cast<std::uint64_t>(o.frames)) return;
    out.write(reinterpret_cast<const char*>(f.bytes.data()), static_cast<std::streamsize>(f.bytes.size()));
    write_failed = write_failed || !out;
    next_number = f.number + 1;
    ++written_frames;
  };

  ingest::dca1000_source_options so;
  so.address = o.address;
  so.frame_bytes = frame_bytes;
  so.packets.delay_us = o.packet_delay_us;
  so.stop_grace = std::chrono::milliseconds(o.stop_grace_ms);
  if (!o.serial_port.empty()) so.radar = ingest::serial_radar_hooks(o.serial_port, *cfg_text, o.cfg);
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  auto src = ingest::start_dca1000_source(std::move(so), on_frame);
  const auto t0 = std::chrono::steady_clock::now();
  const auto end = o.seconds > 0 ? t0 + std::chrono::duration<double>(o.seconds) : std::chrono::steady_clock::time_point::max();
  for (;;) {
    const auto st = src->status();
    if (st.state == ingest::source_state::error || st.state == ingest::source_state::stopped) break;
    if (g_stop || std::chrono::steady_clock::now() >= end) break;
    {
      std::lock_guard lk(mu);
      if (o.frames > 0 && written_frames >= static_cast<std::uint64_t>(o.frames)) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  src->stop();
  src->join();
  const auto st = src->status();
  {
    std::lock_guard lk(mu);
    out.close();
  }
  if (st.state == ingest::source_state::error) {
    std::error_code ec;
    fs::remove(part, ec);
    return fail_with({pipeline::error_kind::device, st.error, ""});
  }
  if (write_failed || !out) return fail_line("writing " + part.string() + " failed (disk full?)");
  std::error_code ec;
  fs::rename(part, o.out, ec);
  if (ec) return fail_line("cannot rename " + part.string() + " to " + o.out + ": " + ec.message());
  const auto& c = st.counters;
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  json report = {{"file", o.out}, {"frames", written_frames}, {"bytes", written_frames * frame_bytes}, {"frame_bytes", frame_bytes},
                 {"seconds", secs}, {"packets", c.packets}, {"lost_packets", c.lost_packets}, {"lost_bytes", c.lost_bytes},
                 {"out_of_order", c.out_of_order}, {"duplicates", c.duplicates}, {"frames_with_loss", c.frames_with_loss},
                 {"frames_zero_filled", zero_frames}, {"kernel_drops", c.kernel_drops}, {"invalid", c.invalid},
                 {"foreign", c.foreign}, {"restarts", c.restarts}, {"fpga_version", st.fpga_version}, {"warnings", st.warnings}};
  if (o.json) {
    std::cout << report.dump(2) << "\n";
  } else {
    std::printf("wrote %s: %llu frames (%llu bytes) in %.1f s from the DCA1000 %s (FPGA %s)\n", o.out.c_str(),
                static_cast<unsigned long long>(written_frames), static_cast<unsigned long long>(written_frames * frame_bytes), secs,
                o.address.dca_ip.c_str(), st.fpga_version.c_str());
    std::printf("packets %llu, lost %llu (%llu bytes, zero-filled), out of order %llu, duplicates %llu, frames with loss %llu, kernel drops %llu\n",
                static_cast<unsigned long long>(c.packets), static_cast<unsigned long long>(c.lost_packets),
                static_cast<unsigned long long>(c.lost_bytes), static_cast<unsigned long long>(c.out_of_order),
                static_cast<unsigned long long>(c.duplicates), static_cast<unsigned long long>(c.frames_with_loss),
                static_cast<unsigned long long>(c.kernel_drops));
    for (const auto& w : st.warnings) std::printf("warning: %s\n", w.c_str());
  }
  return 0;
}

}  // namespace llmaterial::cli
