// fit: the model lab's loop in one call (ffmodel fit; docs/lab-effects.md, "The loop"). Repeats
//     diagnose on the training log -> add the best claimed, plausible effect of each joint (or
//     the arm-level payload) -> check it on the validation log -> keep it or revert it
// until no joint has a claimed effect left (every moving joint at its noise floor, or nothing
// explains its residual) or no change lowers the validation error. Rigid-body identification
// (lab/rigid_body.hpp) is a candidate when no vocabulary effect is left and a joint is still
// above its noise floor, fitted with each friction form the model admits (the configured one,
// coulomb-viscous, keep; the consistent one that lowers the validation error most wins), and
// tried again (at most twice in all) when effects were kept since its last try. Having no
// diagnose claim, it must explain >= kClaimExplained of the validation residual (sum of rmse^2
// over the moving joints). FitOptions::rigid_first (fit --rigid-first): also tried in round 1,
// before the vocabulary effects (then at most three times in all).
//
// Acceptance (the loop never raises the validation error): a change is kept only when it lowers
// the validation rmse (rest excluded, as compare) of at least one joint it changes and raises it
// on none; otherwise it is reverted and listed as rejected with the reason. A joint-level effect
// changes its joint; the payload and the rigid body change every moving joint. A change is
// only proposed when diagnose claims it (held-out explained >= 0.03, not at the noise floor,
// inside the physical bounds), so pure noise gets nothing. Not RT.
#pragma once

#include "tools/ffmodel/cli.hpp"
#include "tools/ffmodel/lab/add.hpp"
#include "tools/ffmodel/lab/rigid_body.hpp"

#include <map>
#include <optional>
#include <string>
#include <vector>

namespace ff::ffmodel::lablib {

struct FitOptions {
  double rated_payload_kg = 0.0;  // as DiagnoseOptions
  int max_rounds = 8;             // diagnose/add rounds
  bool rigid_body = true;         // try identify --rigid-body when no effect is left
  bool rigid_first = false;       // and once before the vocabulary effects (round 1)
  RigidBodyOptions rigid;
};

// One change tried (kept or reverted), a row of the revision table.
struct FitRevision {
  int round = 0;
  std::string effect;            // vocabulary name, "payload" or "rigid_body"
  std::vector<int> joints0;      // joints it was fitted on
  std::vector<int> changed0;     // moving joints whose prediction it changes (acceptance checks these)
  std::map<std::string, double> params;
  double explained = 0.0;        // diagnose's held-out explained fraction on its joint (rigid body: of the
                                 // validation residual over the moving joints; NaN: payload)
  // Per joint of the model (NaN: joint not scored on that log), rest excluded, effort units.
  std::vector<double> train_before, train_after, val_before, val_after;
  bool accepted = false;
  std::string reason;            // why kept, or why reverted
};

// An accepted change, in order (the CLI splices them into the config text one after the other).
struct FitStep {
  int revision = 0;                   // index into FitResult::revisions
  std::optional<AddResult> add;
  std::optional<RigidBodyFit> rigid;
  model::Model before, after;
};

struct FitResult {
  model::Model fitted;
  std::vector<FitRevision> revisions;  // in the order tried
  std::vector<FitStep> steps;          // the accepted ones
  std::vector<double> train_before, train_after, val_before, val_after, noise_train;  // per joint
  int rounds = 0;
  std::string stop_reason;
};

// train: the rows fitted (diagnose, add); validation: the rows that decide.
Result<FitResult> fit_model(const model::Model& m, const log::Log& train, const log::Log& validation,
                            const FitOptions& options = {});

// The revision table as JSON (ffmodel fit --json "revisions", stored in the history for report)
// and as text (one line per change tried; "+" kept, "-" reverted).
Json fit_revisions_json(const FitResult& r);
std::string fit_revisions_text(const Json& revisions, const std::string& unit);

}  // namespace ff::ffmodel::lablib
