#include "llmaterial/dsp/geometry.hpp"

#include <cmath>
#include <sstream>

namespace llmaterial::dsp {

const char* to_string(shape_kind s) noexcept {
  switch (s) {
    case shape_kind::sphere: return "sphere";
    case shape_kind::cylinder: return "cylinder";
    case shape_kind::plate: return "plate";
    case shape_kind::box: return "box";
  }
  return "sphere";
}

std::optional<shape_kind> shape_from_string(std::string_view s) noexcept {
  if (s == "sphere") return shape_kind::sphere;
  if (s == "cylinder") return shape_kind::cylinder;
  if (s == "plate") return shape_kind::plate;
  if (s == "box") return shape_kind::box;
  return std::nullopt;
}

namespace {
// A tabletop object is centimetres to decimetres; 10 m is a generous upper bound that still
// catches unit mistakes (millimetres given as metres).
constexpr double max_dimension_m = 10.0;

tl::unexpected<error> bad_dimension(const char* field, double value) {
  std::ostringstream os;
  os << "geometry: " << field << " must be a finite number in (0, " << max_dimension_m
     << "] metres (got " << value << ")";
  return fail(error_kind::invalid_argument, os.str());
}
}  // namespace

result<geometry_hint> validate(const geometry_hint& g) {
  auto check = [](const char* field, double v) -> result<void> {
    if (!std::isfinite(v) || v <= 0 || v > max_dimension_m) return bad_dimension(field, v);
    return {};
  };
  result<void> r;
  switch (g.shape) {
    case shape_kind::sphere:
      r = check("radius_m", g.radius_m);
      break;
    case shape_kind::cylinder:
      r = check("radius_m", g.radius_m);
      if (r) r = check("height_m", g.height_m);
      break;
    case shape_kind::plate:
      r = check("width_m", g.width_m);
      if (r) r = check("height_m", g.height_m);
      break;
    case shape_kind::box:
      r = check("width_m", g.width_m);
      if (r) r = check("height_m", g.height_m);
      if (r) r = check("depth_m", g.depth_m);
      break;
  }
  if (!r) return tl::unexpected(r.error());
  if (g.wall_thickness_m) {
    const double t = *g.wall_thickness_m;
    if (!std::isfinite(t) || t <= 0 || t >= 0.05) {
      std::ostringstream os;
      os << "geometry: wall_thickness_m must be a finite number in (0, 0.05) metres (got " << t << ")";
      return fail(error_kind::invalid_argument, os.str());
    }
    if (g.hollow == false)
      return fail(error_kind::invalid_argument, "geometry: wall_thickness_m describes a hollow object, but the hint says it is solid");
  }
  return g;
}

}  // namespace llmaterial::dsp
