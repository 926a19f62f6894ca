#pragma once
// What the scene JSON files of llmaterial_sim share (private to the library):
//   scene_json.cpp          parsing scene JSON (the format is described at its top)
//   scene_json_write.cpp    scene, object and truth JSON written back
//   scene_presets.cpp       the built-in scenes
//   scene_dataset.cpp       simulating a scene and writing the dataset directory
#include <string>

#include <nlohmann/json.hpp>
#include <tl/expected.hpp>

#include "llmaterial/dsp/simulator.hpp"

namespace llmaterial::sim::detail {

inline constexpr double pi = 3.14159265358979323846;
using unexpected = tl::unexpected<std::string>;

template <class T>
using expected = tl::expected<T, std::string>;

/// A number as an error message shows it (ostream's default format).
std::string num(double v);
/// Whether an object name can name a directory: letters, digits, '_', '-', '.', not "." or "..".
bool safe_name(const std::string& n);

/// An object as scene JSON (scene_json_write.cpp; scene_from_json reads it back).
nlohmann::json object_to_json(const dsp::scene_object& o);
/// The geometry hint a dataset ships for an object (geometry.json): its shape and hollow/solid.
nlohmann::json hint_json(const dsp::scene_object& o);

}  // namespace llmaterial::sim::detail
