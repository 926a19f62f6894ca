#pragma once
/// Geometry hints (conventions.md §4): the shape of the measured object, as the caller knows it
/// from vision or by hand. Cylinder axes are vertical; plates and box faces face the radar.
#include <optional>
#include <string>
#include <string_view>

#include "llmaterial/dsp/error.hpp"

namespace llmaterial::dsp {

enum class shape_kind { sphere, cylinder, plate, box };

/// Dimensions in metres; which fields are used depends on the shape.
struct geometry_hint {
  shape_kind shape = shape_kind::sphere;
  double radius_m = 0;  ///< sphere, cylinder
  double height_m = 0;  ///< cylinder, plate, box
  double width_m = 0;   ///< plate, box
  double depth_m = 0;   ///< box
  // Optional, beyond the four shapes of conventions.md §4 (docs/physics.md §4): what a camera or a
  // person can add. The DSP does not use them (σ_PEC is the outer shape's either way); the
  // reasoners do — a hollow object is a thin-walled container, a solid one a bulk body.
  std::optional<bool> hollow = std::nullopt;  ///< JSON "hollow": true/false, or "solid": the opposite
  std::optional<double> wall_thickness_m = std::nullopt;  ///< implies hollow; (0, 0.05) m
};

const char* to_string(shape_kind s) noexcept;
std::optional<shape_kind> shape_from_string(std::string_view s) noexcept;

/// Checks that every dimension the shape uses is finite and positive (and below 10 m).
/// Errors: invalid_argument naming the field, e.g. "geometry: radius_m must be > 0 (got -0.02)".
result<geometry_hint> validate(const geometry_hint& g);

}  // namespace llmaterial::dsp
