#include "tools/ffmodel/lab/plausibility.hpp"

#include "tools/ffmodel/cli.hpp"

#include <cmath>
#include <functional>
#include <vector>

namespace ff::ffmodel::lablib {

namespace {

using Params = std::map<std::string, double>;

double get(const Params& p, const char* k) {
  const auto it = p.find(k);
  return it == p.end() ? 0.0 : it->second;
}

// One row of the table: the effect, the bound in words and its test (true = inside).
struct Bound {
  const char* effect;
  std::function<std::string(const PlausibilityContext&)> text;
  std::function<bool(const Params&, const PlausibilityContext&)> inside;
};

const std::vector<Bound>& table() {
  static const std::vector<Bound> t = {
      {"payload", [](const auto& c) { return fmt("mass in [0, %.3g kg] (%g x the rated payload %.3g kg)", kPayloadMaxRated * c.rated_payload_kg, kPayloadMaxRated, c.rated_payload_kg); },
       [](const Params& p, const auto& c) {
         const double m = get(p, "mass_kg");
         return m >= 0.0 && m <= kPayloadMaxRated * c.rated_payload_kg;
       }},
      {"payload", [](const auto&) { return fmt("centre of mass within %g m of the flange", kPayloadComMax_m); },
       [](const Params& p, const auto&) {
         return std::hypot(get(p, "cx_m"), get(p, "cy_m"), get(p, "cz_m")) <= kPayloadComMax_m;
       }},
      {"inertia", [](const auto& c) { return fmt("effective inertia M_jj + j > 0 over the log (min M_jj %.4g kg m^2)", c.inertia_min_kg_m2); },
       [](const Params& p, const auto& c) { return c.inertia_min_kg_m2 + get(p, "j_kg_m2") > 0.0; }},
      {"inertia", [](const auto& c) { return fmt("j <= %g x the model's inertia (%.4g kg m^2)", kInertiaMaxFactor, kInertiaMaxFactor * c.inertia_mean_kg_m2); },
       [](const Params& p, const auto& c) { return get(p, "j_kg_m2") <= kInertiaMaxFactor * c.inertia_mean_kg_m2; }},
      {"inertia", [](const auto&) { return std::string("j >= 0 when ddq is the raw difference of dq (--ddq-filter off): a lower inertia is then the noise's bias"); },
       [](const Params& p, const auto& c) { return !c.ddq_raw_difference || get(p, "j_kg_m2") >= 0.0; }},
      {"stribeck", [](const auto& c) { return fmt("Stribeck extra delta_fs <= %g x fc (%.4g Nm)", kStribeckMaxCoulomb, kStribeckMaxCoulomb * c.coulomb_Nm); },
       [](const Params& p, const auto& c) { return c.coulomb_Nm <= 0.0 || get(p, "delta_fs_Nm") <= kStribeckMaxCoulomb * c.coulomb_Nm; }},
      {"stribeck", [](const auto& c) {
         return fmt("Stribeck velocity vs resolved by the log: exp(-(%.4g rad/s / vs)^exponent) >= %g at the slowest scored "
                    "speed (below the rest threshold nothing is scored) and vs <= the top speed %.4g rad/s",
                    c.stribeck_v_scored_min_rad_s, kStribeckSeenMin, c.stribeck_v_scored_max_rad_s);
       },
       [](const Params& p, const auto& c) {
         const double ex = p.count("exponent") ? get(p, "exponent") : 2.0;
         return stribeck_shape_resolved(get(p, "vs_rad_s"), ex, c);
       }},
      {"stribeck", [](const auto& c) { return fmt("delta_fs <= the peak torque %.4g Nm", c.peak_torque_Nm); },
       [](const Params& p, const auto& c) { return get(p, "delta_fs_Nm") <= kTorqueMaxPeak * c.peak_torque_Nm; }},
      {"load_friction", [](const auto&) { return fmt("mu in [0, %g]", kLoadFrictionMuMax); },
       [](const Params& p, const auto&) { return get(p, "mu") >= 0.0 && get(p, "mu") <= kLoadFrictionMuMax; }},
      {"torque_constant", [](const auto& c) { return fmt("Kt ratio (true / configured) in [%g, %g]", kKtRatioMin, kKtRatioMax); (void)c; },
       [](const Params& p, const auto& c) {
         const double r = get(p, "kt_ratio") / c.kt_ratio_config;
         return r >= kKtRatioMin && r <= kKtRatioMax;
       }},
      {"current_offset", [](const auto& c) { return fmt("|i0| <= %g x the rated current (%.3g A)", kOffsetMaxRated, kOffsetMaxRated * c.rated_current_A); },
       [](const Params& p, const auto& c) { return std::abs(get(p, "i0_A")) <= kOffsetMaxRated * c.rated_current_A; }},
      {"torque_offset", [](const auto& c) { return fmt("|tau0| <= %g x the peak torque (%.3g Nm)", kTorqueOffsetMaxPeak, kTorqueOffsetMaxPeak * c.peak_torque_Nm); },
       [](const Params& p, const auto& c) { return std::abs(get(p, "tau0_Nm")) <= kTorqueOffsetMaxPeak * c.peak_torque_Nm; }},
      {"coulomb", [](const auto& c) { return fmt("fc <= the peak torque %.4g Nm", c.peak_torque_Nm); },
       [](const Params& p, const auto& c) { return get(p, "fc_Nm") <= kTorqueMaxPeak * c.peak_torque_Nm; }},
      {"viscous", [](const auto& c) { return fmt("fv x the log's top speed <= the peak torque %.4g Nm", c.peak_torque_Nm); },
       [](const Params& p, const auto& c) { return get(p, "fv_Nm_s_per_rad") * c.speed_max_rad_s <= kTorqueMaxPeak * c.peak_torque_Nm; }},
      {"velocity_poly", [](const auto& c) { return fmt("|fb v^2| + |ft v^3| at the log's top speed <= the peak torque %.4g Nm", c.peak_torque_Nm); },
       [](const Params& p, const auto& c) {
         const double v = c.speed_max_rad_s;
         return std::abs(get(p, "fb_Nm_s2_per_rad2")) * v * v + std::abs(get(p, "ft_Nm_s3_per_rad3")) * v * v * v <=
                kTorqueMaxPeak * c.peak_torque_Nm;
       }},
      {"temperature_viscous", [](const auto& c) { return fmt("viscous coefficient fv + dfv/dT (T - Tref) >= 0 over the log's %.1f..%.1f C", c.temp_lo_C, c.temp_hi_C); },
       [](const Params& p, const auto& c) {
         const double d = get(p, "dfv_dT_Nm_s_per_rad_K"), ref = get(p, "reference_C");
         // Without a modelled fv the fit's own slope at the reference is the viscous term.
         if (c.viscous_Nm_s_per_rad <= 0.0) return true;
         return c.viscous_Nm_s_per_rad + d * (c.temp_lo_C - ref) >= 0.0 && c.viscous_Nm_s_per_rad + d * (c.temp_hi_C - ref) >= 0.0;
       }},
      {"position_ripple", [](const auto& c) { return fmt("ripple amplitude (sum of the harmonics) <= the peak torque %.4g Nm", c.peak_torque_Nm); },
       [](const Params& p, const auto& c) {
         double a = 0.0;
         for (const char* h : {"1", "2", "3"})
           a += std::hypot(get(p, (std::string("a") + h + "_Nm").c_str()), get(p, (std::string("b") + h + "_Nm").c_str()));
         return a <= kTorqueMaxPeak * c.peak_torque_Nm;
       }},
      {"hysteresis", [](const auto& c) { return fmt("Dahl level fc in [%g, %g] x the model's Coulomb level (%.4g Nm) it replaces", kHysteresisLevelMin, kHysteresisLevelMax, c.coulomb_Nm); },
       [](const Params& p, const auto& c) {
         if (c.coulomb_Nm <= 0.0) return true;
         const double r = get(p, "fc_Nm") / c.coulomb_Nm;
         return r >= kHysteresisLevelMin && r <= kHysteresisLevelMax;
       }},
      {"hysteresis", [](const auto& c) { return fmt("pre-sliding distance fc/sigma in (%.3g, %g] rad (at the search's lower end it is a Coulomb step)", c.presliding_min_rad, kHysteresisPreslidingMax_rad); },
       [](const Params& p, const auto& c) {
         const double s = get(p, "sigma_Nm_per_rad");
         if (s <= 0.0) return false;
         const double x0 = get(p, "fc_Nm") / s;
         return x0 > 1.0001 * c.presliding_min_rad && x0 <= kHysteresisPreslidingMax_rad;
       }},
  };
  return t;
}

std::string percent(double x) { return fmt("%.0f %%", 100.0 * std::abs(x)); }

std::string meaning_of(const std::string& effect, const Params& p, const PlausibilityContext& c) {
  if (effect == "inertia" && c.inertia_mean_kg_m2 > 0.0) {
    const double j = get(p, "j_kg_m2"), rel = j / c.inertia_mean_kg_m2;
    return j < 0 ? "the model's inertia is " + percent(rel) + " too high (mean M_jj " + fmt("%.4g", c.inertia_mean_kg_m2) + " kg m^2)"
                 : "the model's inertia is " + percent(rel) + " too low (mean M_jj " + fmt("%.4g", c.inertia_mean_kg_m2) + " kg m^2)";
  }
  if (effect == "torque_constant") {
    const double r = get(p, "kt_ratio") / c.kt_ratio_config;
    return r < 1 ? "the motor's torque constant is " + percent(1 - r) + " below the configured Kt (the model's Kt is too high)"
                 : "the motor's torque constant is " + percent(r - 1) + " above the configured Kt (the model's Kt is too low)";
  }
  if (effect == "current_offset") return fmt("the current sensor reads %+.4g A at zero current", get(p, "i0_A"));
  if (effect == "torque_offset") return fmt("the torque sensor reads %+.4g Nm at zero torque", get(p, "tau0_Nm"));
  if (effect == "temperature_viscous") {
    const double d = get(p, "dfv_dT_Nm_s_per_rad_K");
    return fmt("viscous friction %s by %.4g Nm s/rad per K as the joint warms", d < 0 ? "falls" : "rises", std::abs(d));
  }
  if (effect == "hysteresis" && get(p, "sigma_Nm_per_rad") > 0)
    return fmt("Coulomb friction builds up over %.3g deg of travel after each reversal (Dahl level %.4g Nm%s)",
               get(p, "fc_Nm") / get(p, "sigma_Nm_per_rad") * 57.29577951308232, get(p, "fc_Nm"),
               c.coulomb_Nm > 0 ? fmt(", %.2f x the model's Coulomb level", get(p, "fc_Nm") / c.coulomb_Nm).c_str() : "");
  if (effect == "payload")
    return fmt("%.4g kg at %.3g m from the flange", get(p, "mass_kg"), std::hypot(get(p, "cx_m"), get(p, "cy_m"), get(p, "cz_m")));
  return "";
}

}  // namespace

bool stribeck_shape_resolved(double vs, double exponent, const PlausibilityContext& c) {
  if (!(vs > 0.0)) return false;
  if (c.stribeck_v_scored_min_rad_s > 0.0 &&
      std::exp(-std::pow(c.stribeck_v_scored_min_rad_s / vs, exponent)) < kStribeckSeenMin)
    return false;
  return !(c.stribeck_v_scored_max_rad_s > 0.0) || vs <= c.stribeck_v_scored_max_rad_s;
}

Plausibility judge(const std::string& effect, const Params& params, const PlausibilityContext& c) {
  Plausibility out;
  for (const auto& [name, v] : params)
    if (!std::isfinite(v)) {
      out.ok = false;
      out.bound = "parameter " + name + " is not finite";
      return out;
    }
  for (const Bound& b : table()) {
    if (effect != b.effect || b.inside(params, c)) continue;
    out.ok = false;
    out.bound = b.text(c);
    break;
  }
  out.meaning = meaning_of(effect, params, c);
  return out;
}

}  // namespace ff::ffmodel::lablib
