// frame_processor::detect_frame (CFAR on the RD map, each detection placed in range, velocity
// and a quick FFT angle) and select_target (the detection a window or hint asks for, or an
// error that says what the strongest cell there looked like).
#include "frame_processor_impl.hpp"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <string>

namespace llmaterial::dsp {

namespace {

std::string fmt(double v, int prec = 2) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(prec) << v;
  return os.str();
}

}  // namespace

result<void> frame_processor::detect_frame() {
  impl& s = *p_;
  // 6. CFAR, and physical coordinates (with a quick FFT angle) for every grouped detection.
  auto found = s.cfar->detect(s.rd.values);
  if (!found) return tl::unexpected(found.error());
  s.dets.clear();
  for (const auto& c : *found) {
    detection dt;
    dt.range_bin = c.row;
    dt.doppler_bin = c.col;
    dt.range_m = c.row * s.range_bin_m;
    dt.velocity_mps = (c.col - s.zd) * s.velocity_bin_mps;
    dt.power = c.power;
    dt.threshold = c.threshold;
    dt.angle_valid = s.cell_angle(c.row, c.col, dt.angle_deg);
    if (s.dets.size() < s.dets.capacity()) s.dets.push_back(dt);
  }
  return {};
}

result<target_cell> frame_processor::select_target(const target_window& win, const target_hint* hint) const {
  const impl& s = *p_;
  int best = -1, best_static = -1;
  for (std::size_t i = 0; i < s.dets.size(); ++i) {
    const auto& d = s.dets[i];
    bool ok;
    if (hint) {
      ok = std::fabs(d.range_m - hint->range_m) <= hint->range_tolerance_m;
      if (ok && hint->angle_deg) ok = d.angle_valid && std::fabs(d.angle_deg - *hint->angle_deg) <= hint->angle_tolerance_deg;
    } else {
      ok = d.range_m >= win.min_range_m && d.range_m <= win.max_range_m;
      if (ok && d.angle_valid) ok = d.angle_deg >= win.min_angle_deg && d.angle_deg <= win.max_angle_deg;
    }
    if (!ok) continue;
    if (best < 0 || d.power > s.dets[static_cast<std::size_t>(best)].power) best = static_cast<int>(i);
    if (d.doppler_bin == s.zd && (best_static < 0 || d.power > s.dets[static_cast<std::size_t>(best_static)].power)) {
      best_static = static_cast<int>(i);
    }
  }
  const int pick = (win.prefer_static && best_static >= 0) ? best_static : best;
  if (pick >= 0) return target_cell{s.dets[static_cast<std::size_t>(pick)].range_bin, s.dets[static_cast<std::size_t>(pick)].doppler_bin};

  // Nothing: say what was searched and what the strongest cell there looked like.
  const double r0 = hint ? hint->range_m - hint->range_tolerance_m : win.min_range_m;
  const double r1 = hint ? hint->range_m + hint->range_tolerance_m : win.max_range_m;
  const int k0 = std::clamp(static_cast<int>(std::ceil(r0 / s.range_bin_m)), 0, s.n - 1);
  const int k1 = std::clamp(static_cast<int>(std::floor(r1 / s.range_bin_m)), 0, s.n - 1);
  int bk = k0, bd = s.zd;
  float bp = -1;
  for (int k = k0; k <= k1; ++k) {
    for (int d = 0; d < s.l; ++d) {
      if (s.rd(k, d) > bp) {
        bp = s.rd(k, d);
        bk = k;
        bd = d;
      }
    }
  }
  std::copy(s.rd.values.begin(), s.rd.values.end(), s.scratch.begin());
  auto mid = s.scratch.begin() + static_cast<std::ptrdiff_t>(s.scratch.size() / 2);
  std::nth_element(s.scratch.begin(), mid, s.scratch.end());
  const double median = std::max(static_cast<double>(*mid), 1e-30);
  std::string where;
  if (hint) {
    where = "near the hint " + fmt(hint->range_m) + " m +/- " + fmt(hint->range_tolerance_m) + " m";
    if (hint->angle_deg) where += ", " + fmt(*hint->angle_deg, 1) + " deg +/- " + fmt(hint->angle_tolerance_deg, 1) + " deg";
  } else {
    where = "in range " + fmt(win.min_range_m) + "-" + fmt(win.max_range_m) + " m, angle " + fmt(win.min_angle_deg, 1) +
            " to " + fmt(win.max_angle_deg, 1) + " deg";
  }
  std::string msg = "no CFAR detection " + where + " (" + std::to_string(s.dets.size()) + " detections elsewhere, Pfa " +
                    [&] { std::ostringstream os; os << s.opt.cfar.pfa; return os.str(); }() + ")";
  if (bp >= 0) {
    msg += "; strongest cell there: " + fmt(bk * s.range_bin_m) + " m, " + fmt((bd - s.zd) * s.velocity_bin_mps) +
           " m/s, " + fmt(10 * std::log10(std::max(static_cast<double>(bp), 1e-30) / median), 1) +
           " dB above the RD-map median (CFAR needs about " +
           fmt(10 * std::log10(s.cfar->threshold_factor(bk, bd) + 1e-30), 1) + " dB above its local mean)";
  }
  return fail(error_kind::no_target, msg);
}

}  // namespace llmaterial::dsp
