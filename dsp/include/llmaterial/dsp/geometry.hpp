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
};

const char* to_string(shape_kind s) noexcept;
std::optional<shape_kind> shape_from_string(std::string_view s) noexcept;

/// Checks that every dimension the shape uses is finite and positive (and below 10 m).
/// Errors: invalid_argument naming the field, e.g. "geometry: radius_m must be > 0 (got -0.02)".
result<geometry_hint> validate(const geometry_hint& g);

}  // namespace llmaterial::dsp
