#include "tools/ffmodel/lab/fit.hpp"

#include "tools/ffmodel/lab/candidates.hpp"
#include "tools/ffmodel/lab/compare.hpp"
#include "tools/ffmodel/lab/diagnose.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <set>
#include <tuple>

namespace ff::ffmodel::lablib {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Claimed candidates of one joint tried per round (each one add on the training rows).
constexpr int kMaxTried = 4;
constexpr int kMaxRigidTries = 2;  // + 1 with FitOptions::rigid_first
using JU = std::size_t;
inline JU u(int i) { return static_cast<JU>(i); }

// Per joint rmse of the moving rows (NaN: the joint never moves in this log).
std::vector<double> rmse_per_joint(const log::Log& lg, const Prediction& p) {
  std::vector<double> r;
  for (int j = 0; j < lg.joints; ++j) {
    const lab::FitStats s = lab::fit_stats(lg.effort[u(j)], p.predicted[u(j)], p.moving[u(j)]);  // compare's rmse
    r.push_back(s.n > 0 ? s.rmse : kNaN);
  }
  return r;
}

// A proposal evaluated on the validation log, not yet applied.
struct Trial {
  FitRevision rev;
  model::Model after;
  std::vector<FitStep> steps;  // 1 (or 2: the payload with one joint's Kt/offset on top)
  double gain = 0.0;           // sum over changed joints of (val_before^2 - val_after^2) / noise^2
  std::vector<int> friction_only;  // the change is in these joints' friction only (empty: anything)
};

// One add's result as a trial of `rev` on `before`.
Trial trial_of(FitRevision rev, const model::Model& before, AddResult&& added, std::vector<int> friction_only) {
  Trial t;
  t.rev = std::move(rev);
  t.friction_only = std::move(friction_only);
  t.rev.params = added.params;
  t.after = added.fitted;
  FitStep s;
  s.before = before;
  s.after = t.after;
  s.add = std::move(added);
  t.steps.push_back(std::move(s));
  return t;
}

// Names the first changed joint whose validation rmse rises, or says that none falls ("" = keep).
std::string verdict(const std::vector<int>& changed0, const std::vector<double>& before, const std::vector<double>& after) {
  bool falls = false;
  for (int j : changed0) {
    const double b = before[u(j)], a = after[u(j)];
    if (!std::isfinite(b)) continue;
    if (!std::isfinite(a) || a > b * (1.0 + 1e-12))
      return fmt("reverted: raises the validation rmse of joint %d (%.4g -> %.4g)", j + 1, b, a);
    if (a < b) falls = true;
  }
  return falls ? "" : "reverted: lowers the validation rmse of no joint";
}

}  // namespace

Result<FitResult> fit_model(const model::Model& m0, const log::Log& T, const log::Log& V, const FitOptions& o) {
  return guarded([&]() -> FitResult {
    const int n = m0.joints();
    if (T.joints != n || V.joints != n)
      invalid_input(fmt("the logs have %d and %d joints, the model %d", T.joints, V.joints, n));
    FitResult res;
    model::Model m = m0;
    Prediction pT = predict(m, T).value(), pV = predict(m, V).value();
    std::vector<double> rT = rmse_per_joint(T, pT), rV = rmse_per_joint(V, pV);
    // The predictions of a candidate model: only the changed joints' friction when that is all
    // that differs from the current model (the rigid body is the costly part of a prediction).
    auto rmse_of = [&](const model::Model& c, const std::vector<int>& friction_only) {
      if (friction_only.empty())
        return std::pair{rmse_per_joint(T, predict(c, T).value()), rmse_per_joint(V, predict(c, V).value())};
      std::pair<std::vector<double>, std::vector<double>> r{rT, rV};
      for (int j : friction_only) {
        r.first[u(j)] = lab::fit_stats(T.effort[u(j)], predict_joint_effort(c, T, pT, j).value(), pT.moving[u(j)]).rmse;
        r.second[u(j)] = lab::fit_stats(V.effort[u(j)], predict_joint_effort(c, V, pV, j).value(), pV.moving[u(j)]).rmse;
        if (!std::isfinite(rT[u(j)])) r.first[u(j)] = kNaN;
        if (!std::isfinite(rV[u(j)])) r.second[u(j)] = kNaN;
      }
      return r;
    };
    res.train_before = rT;
    res.val_before = rV;
    for (int j = 0; j < n; ++j) res.noise_train.push_back(score_joint(T, pT, j).noise.sigma);
    std::vector<int> all(u(n));
    std::iota(all.begin(), all.end(), 0);
    // Joints scored on both logs: the ones a change can be judged on.
    std::vector<int> moving0;
    for (int j = 0; j < n; ++j)
      if (std::isfinite(rT[u(j)]) && std::isfinite(rV[u(j)])) moving0.push_back(j);
    if (moving0.empty()) invalid_input("no joint moves in both the training and the validation rows");
    AddOptions ao;
    ao.rated_payload_kg = o.rated_payload_kg;
    DiagnoseOptions dopt;
    dopt.rated_payload_kg = o.rated_payload_kg;
    // Changes reverted since the joint last changed (not proposed again until it does).
    std::set<std::pair<std::string, int>> refused;  // (effect, joint; -1 = arm level)
    // The rigid body is tried when no vocabulary effect is left, again after effects were kept
    // since its last try (they change what the links must explain), at most kMaxRigidTries times.
    const int max_rigid_tries = kMaxRigidTries + (o.rigid_first ? 1 : 0);
    int rigid_tries = o.rigid_body ? 0 : max_rigid_tries;
    bool changed_since_rigid = true;
    auto norm_gain = [&](const std::vector<int>& changed, const std::vector<double>& after) {
      double g = 0.0;
      for (int j : changed) {
        const double s = res.noise_train[u(j)] > 0 ? res.noise_train[u(j)] : 1.0;
        if (std::isfinite(rV[u(j)]) && std::isfinite(after[u(j)]))
          g += (rV[u(j)] * rV[u(j)] - after[u(j)] * after[u(j)]) / (s * s);
      }
      return g;
    };
    // Scores a candidate model on both logs; the revision row is filled in.
    auto judge_trial = [&](Trial& t, int round) {
      t.rev.round = round;
      t.rev.train_before = rT;
      t.rev.val_before = rV;
      std::tie(t.rev.train_after, t.rev.val_after) = rmse_of(t.after, t.friction_only);
      const std::string why = verdict(t.rev.changed0, rV, t.rev.val_after);
      t.rev.accepted = why.empty();
      t.rev.reason = why;
      t.gain = norm_gain(t.rev.changed0, t.rev.val_after);
    };
    auto record_rejected = [&](FitRevision rev, const std::string& why, int round) {
      rev.round = round;
      rev.train_before = rev.train_after = rT;
      rev.val_before = rev.val_after = rV;
      rev.accepted = false;
      rev.reason = why;
      res.revisions.push_back(std::move(rev));
    };
    auto apply = [&](Trial& t, const std::string& why) {
      t.rev.reason = why;
      const int idx = static_cast<int>(res.revisions.size());
      res.revisions.push_back(t.rev);
      for (auto& s : t.steps) {
        s.revision = idx;
        res.steps.push_back(std::move(s));
      }
      m = t.after;
      if (t.friction_only.empty()) {
        pT = predict(m, T).value();
        pV = predict(m, V).value();
      } else {
        update_prediction_friction(m, T, pT, t.friction_only).value();
        update_prediction_friction(m, V, pV, t.friction_only).value();
      }
      rT = t.rev.train_after;
      rV = t.rev.val_after;
      for (auto it = refused.begin(); it != refused.end();) {
        const bool touched = it->second < 0 || std::find(t.rev.changed0.begin(), t.rev.changed0.end(), it->second) !=
                                                   t.rev.changed0.end();
        it = touched ? refused.erase(it) : std::next(it);
      }
    };
    // One add as a trial (nullopt: add refused it, recorded).
    auto add_trial = [&](const model::Model& base, const std::string& effect, const std::vector<int>& joints0,
                         double explained, int round) -> std::optional<Trial> {
      AddOptions aob = ao;
      if (&base == &m) aob.prediction = &pT;
      Result<AddResult> ar = add_effect(base, T, effect, joints0, aob);
      FitRevision rev;
      rev.effect = effect;
      rev.joints0 = joints0;
      rev.explained = explained;
      const bool arm = effect == "payload";
      rev.changed0 = arm ? moving0 : joints0;
      if (!ar.ok()) {
        record_rejected(rev, "not added: " + ar.error().message, round);
        return std::nullopt;
      }
      return trial_of(std::move(rev), base, std::move(ar).value(),
                      !arm && &base == &m ? joints0 : std::vector<int>{});
    };

    // The joint's existing friction re-fitted (nullopt: refused, recorded).
    auto refit_trial = [&](int j, int round) -> std::optional<Trial> {
      AddOptions aob = ao;
      aob.prediction = &pT;
      Result<AddResult> ar = refit_friction(m, T, j, aob);
      FitRevision rev;
      rev.effect = kRefitFriction;
      rev.joints0 = {j};
      rev.changed0 = {j};
      rev.explained = ar.ok() ? ar.value().explained : kNaN;
      if (!ar.ok()) {
        record_rejected(rev, "not re-fitted: " + ar.error().message, round);
        return std::nullopt;
      }
      return trial_of(std::move(rev), m, std::move(ar).value(), {j});
    };

    int round = 0;
    // The rigid body, with each friction form the current model admits (the configured one,
    // else keep; and coulomb-viscous); the consistent fit that lowers the validation error most
    // is kept. True when one was kept.
    auto try_rigid_body = [&]() -> bool {
      if (rigid_tries < max_rigid_tries && changed_since_rigid) {
        ++rigid_tries;
        changed_since_rigid = false;
        std::vector<FrictionForm> forms{o.rigid.friction};
        if (o.rigid.friction == FrictionForm::scale) forms.push_back(FrictionForm::coulomb_viscous);
        if (o.rigid.friction != FrictionForm::keep) forms.push_back(FrictionForm::keep);
        std::optional<Trial> best;
        std::string best_form;
        for (FrictionForm form : forms) {
          FitRevision rev;
          rev.effect = "rigid_body";
          rev.joints0 = all;
          rev.changed0 = moving0;
          rev.explained = kNaN;
          RigidBodyOptions ro = o.rigid;
          ro.friction = form;
          try {
            // A form the model does not admit (e.g. coulomb-viscous on a Dahl joint): the
            // configured form falls back to keep (only the links and offsets fitted).
            RigidBodyFit rb = [&] {
              try {
                return identify_rigid_body(m, T, ro);
              } catch (const CliError&) {
                if (form != o.rigid.friction || form == FrictionForm::keep) throw;
                ro.friction = FrictionForm::keep;
                return identify_rigid_body(m, T, ro);
              }
            }();
            const std::string fname = friction_form_name(rb.form);
            Trial t;
            t.rev = rev;
            t.after = rb.fitted;
            int ok_links = 0;
            for (const auto& c : rb.checks) ok_links += c.ok() ? 1 : 0;
            t.rev.params["rank"] = rb.rank;
            t.rev.params["links_consistent"] = ok_links;
            FitStep st;
            st.before = m;
            st.after = rb.fitted;
            st.rigid = std::move(rb);
            t.steps.push_back(std::move(st));
            judge_trial(t, round);
            // The rigid body has no diagnose claim: it must explain at least the claim
            // threshold's fraction of the validation residual (sum over the moving joints of
            // rmse^2, before -> after), or it is a fit of noise with many parameters.
            double ss_before = 0.0, ss_after = 0.0;
            for (int j : moving0) {
              ss_before += rV[u(j)] * rV[u(j)];
              ss_after += t.rev.val_after[u(j)] * t.rev.val_after[u(j)];
            }
            const double explained = ss_before > 0.0 ? 1.0 - ss_after / ss_before : 0.0;
            t.rev.explained = explained;
            if (t.rev.accepted && ok_links != n) {
              t.rev.accepted = false;
              t.rev.reason = "reverted: a link is not physically consistent (friction " + fname + ")";
            } else if (t.rev.accepted && !(explained >= kClaimExplained)) {
              t.rev.accepted = false;
              t.rev.reason = fmt("reverted: explains %.4f of the validation residual (claim threshold %.2f) (friction %s)",
                                 explained, kClaimExplained, fname.c_str());
            }
            if (!t.rev.accepted) {
              if (t.rev.reason.find("(friction ") == std::string::npos) t.rev.reason += " (friction " + fname + ")";
              res.revisions.push_back(t.rev);
              continue;
            }
            if (best && best->gain >= t.gain) {
              t.rev.accepted = false;
              t.rev.reason = fmt("not kept: the rigid body with friction %s lowers the validation error more (gain %.4g vs %.4g)",
                                 best_form.c_str(), best->gain, t.gain);
              res.revisions.push_back(t.rev);
              continue;
            }
            if (best) {
              best->rev.accepted = false;
              best->rev.reason = fmt("not kept: the rigid body with friction %s lowers the validation error more (gain %.4g vs %.4g)",
                                     fname.c_str(), t.gain, best->gain);
              res.revisions.push_back(best->rev);
            }
            best = std::move(t);
            best_form = fname;
          } catch (const CliError& e) {
            record_rejected(rev, std::string("not fitted: ") + e.what(), round);
          }
        }
        if (best) {
          apply(*best, "kept: the rigid-body identification (friction " + best_form + ") lowers the validation error");
          return true;
        }
      }
      return false;
    };
    for (round = 1; round <= o.max_rounds; ++round) {
      res.rounds = round;
      const Diagnosis dg = diagnose_joints(m, T, pT, all, dopt).value();
      bool open = false;
      for (const auto& d : dg.joints) open |= d.scored && d.score.moving.n > 0 && !d.at_noise_floor;
      if (!open) {
        res.stop_reason = "every moving joint is at its noise floor";
        break;
      }
      // Optionally the rigid body first (its links then carry what the vocabulary effects would
      // otherwise approximate joint by joint).
      if (round == 1 && o.rigid_first && try_rigid_body()) continue;
      // Joint level: per joint, of its claimed candidates (the first kMaxTried in diagnose's
      // order) the one whose add lowers the joint's validation error most without raising it.
      std::vector<Trial> joint_trials;
      for (const auto& d : dg.joints) {
        if (!d.scored || d.at_noise_floor) continue;
        std::optional<Trial> best;
        int tried = 0;
        for (const auto& c : d.candidates) {
          if (!c.claimed || c.effect == "payload" || refused.count({c.effect, d.joint0})) continue;
          if (tried++ == kMaxTried) break;
          std::optional<Trial> t = add_trial(m, c.effect, {d.joint0}, c.explained, round);
          if (!t) {
            refused.insert({c.effect, d.joint0});
            continue;
          }
          judge_trial(*t, round);
          if (!t->rev.accepted) {
            res.revisions.push_back(t->rev);
            refused.insert({c.effect, d.joint0});
            continue;
          }
          if (best && best->gain >= t->gain) std::swap(best, t);
          if (best) {  // t is the better one now; best the one it beats
            best->rev.accepted = false;
            best->rev.reason = fmt("not kept: %s lowers joint %d's validation error more", t->rev.effect.c_str(), d.joint0 + 1);
            res.revisions.push_back(best->rev);
          }
          best = std::move(t);
        }
        // The joint's existing friction re-fitted as a whole (refit_friction, lab/add.hpp): a
        // term fitted on a level another change moved since (a Stribeck extra on the config's
        // Coulomb before `identify` re-fitted it) is not re-fitted by the adds, which re-fit only
        // the terms a new effect overlaps. Proposed each round for a joint that has effects (a
        // table alone is identify's), beside its claimed effects: the one that lowers the
        // joint's validation error most is kept (an effect add that only works through its
        // re-fitted base terms, e.g. a kt_ratio of 1.000, loses to the refit, which adds
        // nothing); its own claim rule (held-out explained >= kClaimExplained, inside the
        // bounds) and the validation decide, as for an effect.
        const auto& fj = m.friction(d.joint0);
        bool has_effect_terms = false;
        for (const auto& b : detail::base_columns(fj)) has_effect_terms |= b.kind == detail::BaseColumn::effect_linear;
        if (has_effect_terms && !refused.count({kRefitFriction, d.joint0})) {
          std::optional<Trial> t = refit_trial(d.joint0, round);
          if (!t) {
            refused.insert({kRefitFriction, d.joint0});
          } else {
            judge_trial(*t, round);
            if (!t->rev.accepted) {
              res.revisions.push_back(t->rev);
              refused.insert({kRefitFriction, d.joint0});
            } else {
              if (best && best->gain >= t->gain) std::swap(best, t);
              if (best) {
                best->rev.accepted = false;
                best->rev.reason = fmt("not kept: %s lowers joint %d's validation error more", t->rev.effect.c_str(), d.joint0 + 1);
                res.revisions.push_back(best->rev);
              }
              best = std::move(t);
            }
          }
        }
        if (best) joint_trials.push_back(std::move(*best));
      }
      double joint_gain = 0.0;
      for (const auto& t : joint_trials) joint_gain += t.gain;
      // Arm level: the payload over every moving joint when diagnose claims it; when a loaded
      // joint refutes it, the payload fitted without that joint and that joint's Kt (or offset)
      // on top of it (docs/lab-effects.md: a joint-level alternative for the same residual).
      std::vector<Trial> arm_trials;
      if (dg.payload.tried && !refused.count({"payload", -1})) {
        std::vector<std::vector<int>> subsets;  // joints the payload is fitted on; last: the one left out (-1)
        std::vector<int> left_out;
        if (dg.payload.claimed) {
          subsets.push_back(moving0);
          left_out.push_back(-1);
        }
        {  // a joint with a Kt error (or offset) pulls the arm's fit: refuted, out of bounds, or biased
          for (const auto& d : dg.joints) {
            if (std::find(moving0.begin(), moving0.end(), d.joint0) == moving0.end() || d.at_noise_floor) continue;
            const bool alt = std::any_of(d.candidates.begin(), d.candidates.end(), [](const CandidateFit& c) {
              return c.claimed && (c.effect == "torque_constant" || c.effect == "current_offset");
            });
            if (!alt) continue;
            std::vector<int> sub;
            for (int j : moving0)
              if (j != d.joint0) sub.push_back(j);
            subsets.push_back(sub);
            left_out.push_back(d.joint0);
          }
        }
        for (std::size_t s = 0; s < subsets.size(); ++s) {
          std::optional<Trial> t = add_trial(m, "payload", subsets[s], kNaN, round);
          if (!t) continue;
          if (!(t->rev.params["mass_kg"] > 1e-6)) {  // the bounded fit found no mass: nothing to try
            record_rejected(t->rev, "not tried: the payload fit has no mass", round);
            continue;
          }
          const int k = left_out[s];
          if (k >= 0) {
            // The left-out joint's best joint-level alternative on top of the payload.
            std::optional<Trial> best;
            for (const char* e : {"torque_constant", "current_offset"}) {
              if (m.friction(k).has_effect(model::find_effect(e)->kind)) continue;
              std::optional<Trial> t2 = add_trial(t->after, e, {k}, kNaN, round);
              if (!t2) continue;
              judge_trial(*t2, round);
              if (!best || t2->gain > best->gain) best = std::move(t2);
            }
            if (!best) continue;
            t->rev.effect = "payload+" + best->rev.effect;
            t->rev.joints0 = moving0;
            for (const auto& [key, v] : best->rev.params) t->rev.params["joint" + std::to_string(k + 1) + "." + key] = v;
            t->after = best->after;
            t->steps.push_back(std::move(best->steps.front()));
          }
          t->rev.changed0 = moving0;
          judge_trial(*t, round);
          if (t->rev.accepted) arm_trials.push_back(std::move(*t));
          else res.revisions.push_back(t->rev);
        }
        if (arm_trials.empty() && !subsets.empty()) refused.insert({"payload", -1});
      }
      // The arm-level change wins when it lowers the validation error more than the joint-level
      // ones together (one payload, not a Kt error on every pitch joint).
      auto best_arm = std::max_element(arm_trials.begin(), arm_trials.end(),
                                       [](const Trial& a, const Trial& b) { return a.gain < b.gain; });
      bool changed = false;
      if (best_arm != arm_trials.end() && best_arm->gain > joint_gain) {
        for (auto& t : arm_trials)
          if (&t != &*best_arm) {
            t.rev.accepted = false;
            t.rev.reason = fmt("not kept: %s lowers the validation error more (gain %.4g vs %.4g)", best_arm->rev.effect.c_str(),
                               best_arm->gain, t.gain);
            res.revisions.push_back(t.rev);
          }
        for (auto& t : joint_trials) {
          t.rev.accepted = false;
          t.rev.reason = fmt("not kept: the arm-level %s lowers the validation error more (gain %.4g vs %.4g for every "
                             "joint-level change together)",
                             best_arm->rev.effect.c_str(), best_arm->gain, joint_gain);
          res.revisions.push_back(t.rev);
        }
        apply(*best_arm, fmt("kept: lowers the validation error (gain %.4g, joint-level changes together %.4g)",
                             best_arm->gain, joint_gain));
        changed = true;
      } else {
        for (auto& t : arm_trials) {
          t.rev.accepted = false;
          t.rev.reason = fmt("not kept: the joint-level changes together lower the validation error more (gain %.4g vs %.4g)",
                             joint_gain, t.gain);
          res.revisions.push_back(t.rev);
        }
        // Joint-level changes touch one joint each: they are applied together (the joint's
        // friction of each fit; the other joints' predictions do not depend on it).
        for (auto& t : joint_trials) {
          const int j = t.rev.joints0.front();
          model::Model next = m;
          next.set_friction(j, t.after.friction(j));
          t.after = next;
          t.steps.front().before = m;
          t.steps.front().after = next;
          // The rows of the other joints are those of the model before this change.
          for (int k = 0; k < n; ++k)
            if (k != j) {
              t.rev.train_after[u(k)] = rT[u(k)];
              t.rev.val_after[u(k)] = rV[u(k)];
            }
          t.rev.train_before = rT;
          t.rev.val_before = rV;
          apply(t, "kept: lowers the validation rmse of its joint");
          changed = true;
        }
      }
      if (changed) {
        changed_since_rigid = true;
        continue;
      }
      // No vocabulary effect left: the rigid body (once) when a joint is above its noise floor,
      // with each friction form the current model admits (the configured one, else keep; and
      // coulomb-viscous); the consistent fit that lowers the validation error most is kept.
      if (try_rigid_body()) continue;
      res.stop_reason = "no claimed, plausible change lowers the validation error";
      break;
    }
    if (round > o.max_rounds) res.stop_reason = fmt("stopped after %d rounds (--max-rounds)", o.max_rounds);
    res.fitted = m;
    res.train_after = rT;
    res.val_after = rV;
    return res;
  });
}

Json fit_revisions_json(const FitResult& r) {
  Json a = Json::array();
  for (const auto& v : r.revisions) {
    Json joints = Json::array(), changed = Json::array(), params = Json::object(), per = Json::array();
    for (int j : v.joints0) joints.push_back(j + 1);
    for (int j : v.changed0) {
      changed.push_back(j + 1);
      per.push_back({{"joint", j + 1}, {"train_before", num(v.train_before[u(j)])}, {"train_after", num(v.train_after[u(j)])},
                     {"val_before", num(v.val_before[u(j)])}, {"val_after", num(v.val_after[u(j)])}});
    }
    for (const auto& [k, x] : v.params) params[k] = num(x);
    a.push_back({{"round", v.round}, {"effect", v.effect}, {"joints", joints}, {"changed_joints", changed},
                 {"params", params}, {"explained", num(v.explained)}, {"accepted", v.accepted}, {"reason", v.reason},
                 {"per_joint", per}});
  }
  return a;
}

std::string fit_revisions_text(const Json& revisions, const std::string& unit) {
  auto val = [](const Json& x) { return x.is_number() ? fmt("%.4g", x.get<double>()) : std::string("-"); };
  std::string s = "round  effect                 joint  train rmse before -> after   validation rmse before -> after [" +
                  unit + "]\n";
  for (const auto& r : revisions) {
    std::string params;
    for (const auto& [k, x] : r["params"].items()) params += " " + k + "=" + val(x);
    std::string joints;
    for (const auto& j : r["joints"]) joints += (joints.empty() ? "" : ",") + std::to_string(j.get<int>());
    const std::string e = r["effect"].get<std::string>();
    const bool arm = e.rfind("payload", 0) == 0 || e == "rigid_body";
    s += fmt("%c %-4d %-22s %-6s %s\n", r["accepted"].get<bool>() ? '+' : '-', r["round"].get<int>(),
             r["effect"].get<std::string>().c_str(), arm ? "arm" : joints.c_str(), r["reason"].get<std::string>().c_str());
    if (!params.empty()) s += "        params:" + params + "\n";
    for (const auto& p : r["per_joint"])
      s += fmt("        J%-5d %10s -> %-10s        %10s -> %-10s\n", p["joint"].get<int>(), val(p["train_before"]).c_str(),
               val(p["train_after"]).c_str(), val(p["val_before"]).c_str(), val(p["val_after"]).c_str());
  }
  return s;
}

}  // namespace ff::ffmodel::lablib
