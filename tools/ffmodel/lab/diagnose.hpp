// diagnose: ranks the vocabulary effects a joint's model lacks by the fraction of the
// residual they explain on held-out data, checks each fit against the physical bounds
// (lab/plausibility.hpp), and fits the payload once for the whole arm. Not RT.
#pragma once

#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/lab/compare.hpp"
#include "tools/ffmodel/lab/predict.hpp"

#include <map>
#include <string>
#include <vector>

namespace ff::ffmodel::lablib {

// Claim rule: a candidate is claimed when its held-out explained fraction >= kClaimExplained,
// the joint is not at the noise floor and its fit is inside the physical bounds. At the noise
// floor: rmse (rest excluded) <= kNoiseFloorFactor x the noise estimated from the log AND the
// residual is white.
inline constexpr double kClaimExplained = 0.03;
inline constexpr double kNoiseFloorFactor = 1.3;
inline constexpr int kFolds = 5;
// Long logs: diagnose's candidate search uses every k-th row so that at most this many remain.
inline constexpr std::size_t kDiagnoseMaxRows = 60000;
// The payload loads a joint when its fitted torque there has an rms >= this x the joint's noise.
inline constexpr double kPayloadLoadsFactor = 1.0;

struct CandidateFit {
  std::string effect;
  int joint0 = -1;                        // joint the fit is for
  double explained = 0.0;                 // held-out
  double rmse_after = 0.0;                // held-out rmse with the candidate (effort units)
  std::map<std::string, double> params;   // catalogue names and units
  std::string why;
  bool claimed = false;
  bool rejected = false;                  // its best fit breaks a physical bound
  std::string bound;                      // the bound it broke, or why it is refuted / not claimed
  std::string meaning;                    // signed effects: what the sign means
  std::string shape;                      // grid choice, e.g. "vs_rad_s=0.1"
};
struct Ambiguity {
  std::vector<std::string> effects;
  std::string reason;
};
struct JointDiagnosis {
  int joint0 = 0;
  JointScore score;
  bool at_noise_floor = false;
  bool scored = true;                    // false: too few rows per held-out fold (see not_scored)
  std::string not_scored;
  std::vector<CandidateFit> candidates;  // claimed first, then by explained
  std::vector<Ambiguity> ambiguous;
  std::vector<std::string> skipped;      // candidates not tried and why
};
// The arm-level payload: one fit over every moving joint of the log.
struct PayloadVerdict {
  bool tried = false;
  bool claimed = false;
  std::map<std::string, double> params;
  std::vector<int> loads0;               // joints it loads (fitted torque rms >= noise)
  std::string reason;                    // why claimed, refuted or rejected
};
struct DiagnoseOptions {
  // Rated payload for the payload bound; <= 0: estimated as 15 % of the arm's link mass.
  double rated_payload_kg = 0.0;
};
struct Diagnosis {
  std::vector<JointDiagnosis> joints;
  PayloadVerdict payload;
  double rated_payload_kg = 0.0;
  bool rated_payload_estimated = false;
};
Result<Diagnosis> diagnose_joints(const model::Model& m, const log::Log& log, const Prediction& p,
                           const std::vector<int>& joints0, const DiagnoseOptions& options = {});
Json diagnose_json(const log::Log& log, const Diagnosis& d);

}  // namespace ff::ffmodel::lablib
