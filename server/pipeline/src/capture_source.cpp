#include "llmaterial/pipeline/capture_source.hpp"

#include <algorithm>
#include <array>

#include "llmaterial/pipeline/files.hpp"

namespace llmaterial::pipeline {

namespace {

constexpr std::size_t detect_frames = 4;  // what detect_layout analyses (capture.hpp)

}  // namespace

dsp::capture_layout resolve_layout(const dsp::radar_config& cfg, const layout_request& request) {
  dsp::capture_layout l = dsp::default_layout(cfg);
  if (request.lanes) l.lanes = *request.lanes;
  if (request.iq) l.iq = *request.iq;
  if (request.num_lanes) l.num_lanes = *request.num_lanes;
  return l;
}

result<capture_source> open_capture(const capture_data& capture, const dsp::radar_config& cfg,
                                    const layout_request& request) {
  const auto empty = [&] { return fail(error_kind::invalid_capture, "the capture is empty (0 bytes)", capture.name); };
  if (!capture.from_files && capture.bytes.empty()) return empty();
  const std::size_t bpf = cfg.derived.bytes_per_frame;
  capture_source out;
  std::uint64_t stream_bytes = 0;
  std::vector<std::byte> framed;  // a framed file's bytes, only until they are unframed
  if (capture.from_files) {
    auto files = file_frame_source::open(capture.files, bpf);
    if (!files) return tl::unexpected(files.error());
    if (files->stream_bytes() == 0) return empty();
    // Framed records hold their payload out of order and with gaps: they cannot be sliced into
    // frames where they lie, so they are unframed into memory (bounded: unframe_records refuses a
    // stream beyond twice the payload carried).
    std::array<std::byte, 14> head{};
    if (files->stream_bytes() >= head.size()) {
      if (auto r = files->read(0, head); !r) return tl::unexpected(from_dsp(r.error(), capture.name));
    }
    if (files->stream_bytes() >= head.size() && dsp::looks_framed(head)) {
      framed.resize(static_cast<std::size_t>(files->stream_bytes()));
      if (auto r = files->read(0, framed); !r) return tl::unexpected(from_dsp(r.error(), capture.name));
    } else {
      stream_bytes = files->stream_bytes();
      out.frames = std::make_unique<file_frame_source>(std::move(*files));
    }
  }
  if (!out.frames) {
    auto s = dsp::capture_stream::open(capture.from_files ? std::span<const std::byte>(framed) : std::span<const std::byte>(capture.bytes),
                                       out.report);
    if (!s) return tl::unexpected(from_dsp(s.error(), capture.name));
    if (s->framed()) std::vector<std::byte>().swap(framed);  // the unframed copy is all we need
    out.stream = std::move(*s);
    stream_bytes = out.stream->bytes().size();
    out.frames = std::make_unique<dsp::span_frame_source>(out.stream->bytes(), bpf);
  }

  dsp::capture_layout layout = resolve_layout(cfg, request);
  if (request.auto_detect) {
    // The self-check reads the first ≤ 4 frames; the probe layout (interleaved) accepts every RX
    // count and N, so only the stream's own problems (empty, short) are reported here.
    dsp::capture_layout probe = dsp::default_layout(cfg);
    probe.interleaved = true;
    dsp::decode_report scratch;
    auto whole = dsp::describe_stream(static_cast<std::size_t>(stream_bytes), cfg, probe, scratch);
    if (!whole) return tl::unexpected(from_dsp(whole.error(), capture.name));
    const std::size_t n = std::min(*whole, detect_frames);
    std::vector<std::byte> head(n * bpf);
    for (std::size_t f = 0; f < n; ++f) {
      auto bytes = out.frames->frame(f);
      if (!bytes) return tl::unexpected(from_dsp(bytes.error(), capture.name));
      std::copy(bytes->begin(), bytes->end(), head.begin() + static_cast<std::ptrdiff_t>(f * bpf));
    }
    auto det = dsp::detect_layout(head, cfg);
    if (!det) return tl::unexpected(from_dsp(det.error(), capture.name));
    layout = det->best();
    if (request.lanes) layout.lanes = *request.lanes;
    if (request.iq) layout.iq = *request.iq;
    if (request.num_lanes) layout.num_lanes = *request.num_lanes;
    out.detection = std::move(*det);
  }
  auto frames = dsp::describe_stream(static_cast<std::size_t>(stream_bytes), cfg, layout, out.report);
  if (!frames) return tl::unexpected(from_dsp(frames.error(), capture.name));
  return out;
}

}  // namespace llmaterial::pipeline
