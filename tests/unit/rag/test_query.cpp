// build_query (the retrieval query from a measurement) and measurement_from_analysis_json.
#include <gtest/gtest.h>

#include <cmath>

#include "llmaterial/rag/measurement.hpp"
#include "llmaterial/rag/reasoner.hpp"

using namespace llmaterial::rag;
using nlohmann::json;

namespace {

// As `llmaterial demo --json` printed it for the paper preset's glass cup (truth and most of
// capture dropped).
const char* glass_cup_analysis = R"({
  "capture": {"geometry": {"height_m": 0.1, "radius_m": 0.04, "shape": "cylinder"}, "file": "objects/glass_cup/capture.bin"},
  "parameters": {"angle_deg": 4.647824470236524, "fresnel_coefficient": 0.6461999174154122, "range_m": 0.7013813318953961,
                 "rcs_m2": 0.028001204980813498, "reflection_coefficient": 1.9886305226160435,
                 "relative_permittivity": 21.649570814661093, "snr_db": 71.98672596604749, "velocity_mps": 0.0},
  "uncertainty": {"angle_deg": [4.647177086314398, 4.64847185415865], "confidence_level": 0.68,
                  "fresnel_coefficient": [0.6084917638630216, 0.6862448402205263],
                  "range_m": [0.7013774517455028, 0.7013852120452894], "rcs_m2": [0.02778456205595913, 0.02821953712275162],
                  "reflection_coefficient": [1.973244654685429, 2.0041363578965843],
                  "relative_permittivity": [16.87935617876183, 28.884144852819315],
                  "snr_db": [71.96094068463668, 72.01251124745829],
                  "velocity_mps": [-1.5834448962524104e-05, 1.5834448962524104e-05]},
  "flags": {"adc_clipping": false, "background_subtracted": true, "calibrated": true, "conductor_like": false,
            "fov_edge": false, "incidence_deg": 0.0, "incidence_outside_model": false, "low_confidence": false,
            "low_snr": false, "near_field": true, "normalization": "geometry", "polarization": "tm"},
  "notes": []})";

// The metal bottle: conductor-like, ε_r null, Γ_f interval reaching 1.
const char* metal_bottle_analysis = R"({
  "capture": {"geometry": {"height_m": 0.2, "radius_m": 0.033, "shape": "cylinder"}},
  "parameters": {"angle_deg": -25.268, "fresnel_coefficient": 0.99424, "range_m": 0.80226, "rcs_m2": 0.091937,
                 "reflection_coefficient": 5.7083, "relative_permittivity": null, "snr_db": 74.815, "velocity_mps": 0.0},
  "uncertainty": {"fresnel_coefficient": [0.93624, 1.0], "relative_permittivity": null, "rcs_m2": [0.091277, 0.092602]},
  "flags": {"calibrated": true, "conductor_like": true, "near_field": true, "normalization": "geometry", "incidence_deg": 0.0},
  "notes": ["\u0393_f 0.994 \u2265 0.85: conductor-like, \u03b5_r is not defined"]})";

measurement dielectric(double eps, double lo, double hi) {
  measurement m;
  m.relative_permittivity = measured_value{eps, lo, hi};
  const auto g = [](double e) { return (std::sqrt(e) - 1) / (std::sqrt(e) + 1); };
  m.fresnel_coefficient = measured_value{g(eps), g(lo), g(hi)};
  m.normalization = "geometry";
  m.calibrated = true;
  return m;
}

bool has(const std::string& q, const std::string& w) { return q.find(w) != std::string::npos; }

}  // namespace

TEST(MeasurementFromAnalysisJson, ReadsTheCliAnalysis) {
  const auto m = measurement_from_analysis_json(json::parse(glass_cup_analysis));
  ASSERT_TRUE(m.relative_permittivity);
  EXPECT_NEAR(m.relative_permittivity->value, 21.65, 0.01);
  ASSERT_TRUE(m.relative_permittivity->lo && m.relative_permittivity->hi);
  EXPECT_NEAR(*m.relative_permittivity->lo, 16.88, 0.01);
  EXPECT_NEAR(*m.relative_permittivity->hi, 28.88, 0.01);
  ASSERT_TRUE(m.fresnel_coefficient);
  EXPECT_NEAR(m.fresnel_coefficient->value, 0.6462, 1e-4);
  ASSERT_TRUE(m.range_m && m.velocity_mps && m.angle_deg && m.snr_db && m.rcs_m2 && m.reflection_coefficient);
  EXPECT_NEAR(m.range_m->value, 0.7014, 1e-4);
  EXPECT_NEAR(*m.angle_deg->lo, 4.6472, 1e-4);
  EXPECT_EQ(m.normalization, "geometry");
  EXPECT_TRUE(m.calibrated);
  EXPECT_TRUE(m.near_field);
  EXPECT_FALSE(m.conductor_like);
  EXPECT_FALSE(m.low_snr);
  EXPECT_EQ(m.incidence_deg, 0.0);
  EXPECT_EQ(m.geometry.shape, "cylinder");
  EXPECT_DOUBLE_EQ(m.geometry.radius_m, 0.04);
  EXPECT_DOUBLE_EQ(m.geometry.json["radius_m"].get<double>(), 0.04);
  EXPECT_TRUE(m.notes.empty());
}

TEST(MeasurementFromAnalysisJson, ConductorNullsAndOpenIntervals) {
  const auto m = measurement_from_analysis_json(json::parse(metal_bottle_analysis));
  EXPECT_TRUE(m.conductor_like);
  EXPECT_FALSE(m.relative_permittivity) << "null permittivity stays empty";
  ASSERT_TRUE(m.fresnel_coefficient);
  EXPECT_EQ(m.fresnel_coefficient->hi.value_or(0), 1.0);
  ASSERT_EQ(m.notes.size(), 1u);
  EXPECT_NE(m.notes[0].find("conductor-like"), std::string::npos);
  EXPECT_FALSE(m.velocity_mps->lo) << "no uncertainty given for velocity";

  // [lo, null]: open above.
  auto j = json::parse(glass_cup_analysis);
  j["uncertainty"]["relative_permittivity"] = {12.0, nullptr};
  const auto open = measurement_from_analysis_json(j);
  ASSERT_TRUE(open.relative_permittivity);
  EXPECT_EQ(open.relative_permittivity->lo.value_or(0), 12.0);
  EXPECT_FALSE(open.relative_permittivity->hi);
}

TEST(MeasurementFromAnalysisJson, MissingKeysAndWrongTypesAreIgnored) {
  const auto empty = measurement_from_analysis_json(json::object());
  EXPECT_FALSE(empty.relative_permittivity);
  EXPECT_FALSE(empty.fresnel_coefficient);
  EXPECT_EQ(empty.normalization, "prca");
  EXPECT_FALSE(empty.geometry.given());
  EXPECT_TRUE(empty.geometry.json.is_null());

  const auto junk = measurement_from_analysis_json(json::parse(R"({
    "parameters": {"relative_permittivity": "5.6", "fresnel_coefficient": 0.4, "rcs_m2": [1]},
    "uncertainty": {"fresnel_coefficient": "wide"},
    "flags": {"conductor_like": "yes", "low_snr": 1, "normalization": 3, "incidence_deg": "x"},
    "capture": {"geometry": "cylinder"},
    "notes": ["ok", 5]})"));
  EXPECT_FALSE(junk.relative_permittivity);
  ASSERT_TRUE(junk.fresnel_coefficient);
  EXPECT_FALSE(junk.fresnel_coefficient->lo);
  EXPECT_FALSE(junk.rcs_m2);
  EXPECT_FALSE(junk.conductor_like);
  EXPECT_FALSE(junk.low_snr);
  EXPECT_EQ(junk.normalization, "prca");
  EXPECT_EQ(junk.incidence_deg, 0.0);
  EXPECT_FALSE(junk.geometry.given());
  ASSERT_EQ(junk.notes.size(), 1u);

  const auto not_object = measurement_from_analysis_json(json::array({1, 2}));
  EXPECT_FALSE(not_object.fresnel_coefficient);
}

TEST(BuildQuery, ContainsTheMeasuredNumbersAndIntervals) {
  const auto m = measurement_from_analysis_json(json::parse(glass_cup_analysis));
  const std::string q = build_query(m);
  EXPECT_TRUE(has(q, "relative permittivity 21.6")) << q;
  EXPECT_TRUE(has(q, "16.9 to 28.9")) << q;
  EXPECT_TRUE(has(q, "0.646")) << q;
  EXPECT_TRUE(has(q, "cylinder 8.0 cm diameter, 10.0 cm tall")) << q;
  EXPECT_TRUE(has(q, "cup or bottle")) << q;
  EXPECT_TRUE(has(q, "very high apparent permittivity")) << q;
  EXPECT_FALSE(has(q, "conductor")) << q;
}

TEST(BuildQuery, ConductorWords) {
  const auto q = build_query(measurement_from_analysis_json(json::parse(metal_bottle_analysis)));
  EXPECT_TRUE(has(q, "conductor")) << q;
  EXPECT_TRUE(has(q, "metal")) << q;
  EXPECT_TRUE(has(q, "0.994")) << q;
  EXPECT_TRUE(has(q, "relative permittivity not defined")) << q;
}

TEST(BuildQuery, FlagsAddTheirWords) {
  auto m = dielectric(5.7, 5.0, 6.4);
  const std::string clean = build_query(m);
  EXPECT_FALSE(has(clean, "low SNR"));
  m.low_snr = true;
  m.adc_clipping = true;
  m.fov_edge = true;
  m.incidence_outside_model = true;
  m.incidence_deg = 47;
  m.normalization = "prca";
  m.calibrated = false;
  const std::string q = build_query(m);
  for (const char* w : {"low SNR", "ADC clipping", "field-of-view edge", "incidence outside", "47 deg", "PRCA",
                        "low confidence", "not calibrated"})
    EXPECT_TRUE(has(q, w)) << w << " missing in: " << q;
}

TEST(BuildQuery, ChangesWithTheMeasurement) {
  const auto a = dielectric(2.05, 1.95, 2.15), b = dielectric(6.5, 6.0, 7.0);
  const std::string qa = build_query(a), qb = build_query(b);
  EXPECT_NE(qa, qb);
  EXPECT_TRUE(has(qa, "2.05") && has(qa, "1.95 to 2.15")) << qa;
  EXPECT_TRUE(has(qa, "low permittivity")) << qa;
  EXPECT_TRUE(has(qb, "6.50") && has(qb, "moderate permittivity")) << qb;
  // An interval across a regime boundary names both regimes.
  const auto q = build_query(dielectric(3.4, 3.0, 4.0));
  EXPECT_TRUE(has(q, "low permittivity") && has(q, "moderate permittivity")) << q;

  auto box = b;
  box.geometry = geometry_hint_from_json({{"shape", "box"}, {"width_m", 0.15}, {"height_m", 0.12}, {"depth_m", 0.08}});
  EXPECT_TRUE(has(build_query(box), "box 15.0 x 12.0 x 8.0 cm")) << build_query(box);
  auto moving = b;
  moving.velocity_mps = measured_value{0.8, 0.7, 0.9};
  EXPECT_TRUE(has(build_query(moving), "moving target")) << build_query(moving);
}

TEST(BuildQuery, FresnelOnlyAndNothing) {
  measurement m;
  m.fresnel_coefficient = measured_value{0.41, 0.38, 0.44};
  EXPECT_TRUE(has(build_query(m), "0.410")) << build_query(m);
  EXPECT_FALSE(build_query(measurement{}).empty());
}

TEST(ReflectionTarget, FromTheMeasurement) {
  // Normal incidence: the Fresnel coefficient and its interval, σ at least 3 % of Γ_f.
  measurement m = dielectric(6.0, 5.0, 7.2);
  auto t = reflection_target_of(m);
  ASSERT_TRUE(t);
  EXPECT_DOUBLE_EQ(t->value, m.fresnel_coefficient->value);
  EXPECT_NEAR(t->sigma_lo, m.fresnel_coefficient->value - *m.fresnel_coefficient->lo, 1e-12);
  EXPECT_NEAR(t->sigma_hi, *m.fresnel_coefficient->hi - m.fresnel_coefficient->value, 1e-12);
  m = dielectric(6.0, 5.99, 6.01);
  t = reflection_target_of(m);
  ASSERT_TRUE(t);
  EXPECT_NEAR(t->sigma_lo, 0.03 * t->value, 1e-12);
  EXPECT_NEAR(t->sigma_hi, 0.03 * t->value, 1e-12);
  // At 40° a TM reflection is weaker than at normal incidence: the target is its normal-incidence
  // equivalent, the Γ of the same permittivity at 0°.
  m = dielectric(6.0, 5.99, 6.01);
  m.incidence_deg = 40;
  const double psi = 40 * 3.14159265358979323846 / 180;
  const double eps = 6.0, s = std::sin(psi) * std::sin(psi), c = std::cos(psi);
  const double tm = (eps * c - std::sqrt(eps - s)) / (eps * c + std::sqrt(eps - s));  // eq. 8, lossless
  m.fresnel_coefficient->value = std::fabs(tm);
  t = reflection_target_of(m);
  ASSERT_TRUE(t);
  EXPECT_NEAR(t->value, (std::sqrt(6.0) - 1) / (std::sqrt(6.0) + 1), 1e-6);
  // Conductor-like: Γ 1; nothing to search without a Fresnel coefficient.
  measurement metal;
  metal.conductor_like = true;
  t = reflection_target_of(metal);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->value, 1.0);
  EXPECT_FALSE(reflection_target_of(measurement{}));
}

TEST(BuildQuery, HollowOrSolidFromTheHint) {
  measurement m = dielectric(6.0, 5.0, 7.2);
  nlohmann::json g = {{"shape", "cylinder"}, {"radius_m", 0.04}, {"height_m", 0.1}};
  m.geometry = geometry_hint_from_json(g);
  EXPECT_TRUE(has(build_query(m), "cup or bottle size"));
  g["hollow"] = true;
  m.geometry = geometry_hint_from_json(g);
  EXPECT_TRUE(has(build_query(m), "hollow container"));
  g["hollow"] = false;
  m.geometry = geometry_hint_from_json(g);
  const std::string q = build_query(m);
  EXPECT_TRUE(has(q, "solid body"));
  EXPECT_FALSE(has(q, "container"));
}

TEST(GeometryHint, ParsedOnceWithOneMeaningPerKey) {
  // The query and the reasoner used to read wall_thickness_m differently (any value meant hollow
  // to one, only 0 < t < 5 cm to the other): now both read this.
  auto h = geometry_hint_from_json({{"shape", "cylinder"}, {"radius_m", 0.04}, {"height_m", 0.1}, {"wall_thickness_m", 0.0025}});
  EXPECT_EQ(h.shape, "cylinder");
  ASSERT_TRUE(h.wall_thickness_m);
  EXPECT_DOUBLE_EQ(*h.wall_thickness_m, 0.0025);
  ASSERT_TRUE(h.hollow);
  EXPECT_TRUE(*h.hollow);
  // A "wall" of 8 cm is a body: ignored, and it does not make the object hollow.
  h = geometry_hint_from_json({{"shape", "cylinder"}, {"radius_m", 0.04}, {"height_m", 0.1}, {"wall_thickness_m", 0.08}});
  EXPECT_FALSE(h.wall_thickness_m);
  EXPECT_FALSE(h.hollow);
  measurement m = dielectric(6.0, 5.0, 7.2);
  m.geometry = h;
  EXPECT_FALSE(has(build_query(m), "hollow")) << build_query(m);
  // An explicit solid wins over a wall thickness; wrong types and non-positive sizes are ignored.
  h = geometry_hint_from_json({{"shape", "box"}, {"width_m", "wide"}, {"height_m", -1}, {"depth_m", 0.05},
                               {"wall_thickness_m", 0.002}, {"solid", true}});
  EXPECT_EQ(h.width_m, 0.0);
  EXPECT_EQ(h.height_m, 0.0);
  EXPECT_EQ(h.depth_m, 0.05);
  ASSERT_TRUE(h.hollow);
  EXPECT_FALSE(*h.hollow);
  EXPECT_FALSE(geometry_hint_from_json("cylinder").given());
  EXPECT_TRUE(geometry_hint_from_json("cylinder").json.is_null());
}
