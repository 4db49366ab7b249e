// Rigid-body identification (ffmodel identify --rigid-body): the links' inertial parameters
// and per-joint friction fitted to a log, physically consistent, for the config's modified-DH
// frames. Not RT.
//
// Model, per joint j and moving row (|dq_j| >= the rest threshold of engine.hpp):
//     tau_j = Y_j(q, dq, ddq) pi + friction_j(dq_j) [+ offset_j]
// Y = model::inertial_regressor (10 parameters per link, inertia about the link frame origin).
// Friction forms (RigidBodyOptions::friction):
//   keep   the config's friction, fixed;
//   scale  s_j x the config's friction (its amplitudes: table sets, coulomb fc, viscous fv,
//          velocity_poly fb/ft, stribeck delta_fs) + fv_j dq, s_j >= 0, fv_j >= 0: the
//          published form kept, its level corrected (default);
//   coulomb_viscous  fc_j sign(dq) + fv_j dq, both >= 0, replacing the config's friction
//          (only for joints whose friction is a coulomb and/or viscous effect, or none).
// Offsets: a constant sensor bias per joint, fitted in Nm, written as the current_offset effect
// (current logs, i0 = offset / Kt) or the torque_offset effect (torque logs, tau0); bounded as
// the bounds table bounds them (lab/plausibility.hpp: |i0| <= 25 % of the rated current,
// |tau0| <= 5 % of the peak torque), an interval constraint of the physical fit.
// Inertia (RigidBodyOptions::inertia): a signed j_j ddq_j per joint, the vocabulary's inertia
// effect (docs/lab-effects.md), fitted with the links and written as that effect (added to an
// existing one). Bounded (a constraint of the physical fit) to [-kInertiaMinFraction (0.5) x the
// config's smallest M_jj over the log, kInertiaMaxFactor x its mean]; where the fitted links'
// smallest M_jj is smaller than the config's and j falls below -0.5 x it, the lower bound moves
// there and the fit runs again (at most 3 times): the effective inertia M_jj + j stays >= half
// the fitted links' M_jj (the bounds table requires > 0).
//
// Weighting: per joint 1/sigma_j^2, sigma_j = rmse of the unconstrained fit on that joint
// (the joints' noise levels differ by 10x on the Panda).
// Steps:
//  1. One pass over the rows (every k-th row of a log longer than 60 000 rows, k the
//     smallest that leaves at most 60 000) into one streamed QR per joint (lab::LsAccumulator, p columns):
//     S_j(beta) = |R_j beta - z_j|^2 + rho_j^2, so every later step works on p x p factors.
//  2. Base parameters: QR with column pivoting of the weighted, column-scaled factor; rank
//     = columns with |r_kk| > 1e-8 |r_11|; the others are not identifiable from this log
//     (each listed with the independent columns it is a combination of). Unconstrained
//     least squares (minimum norm, lab::solve) for reference: often physically infeasible.
//  3. Physical fit: convex in beta (lab/convex_fit.hpp; Wensing, Kim & Slotine 2017): per link
//     the 4x4 pseudo-inertia
//         J = [0.5 tr(I_O) 1 - I_O, m c; m c^T, m]
//     positive definite (m > 0, inertia about the COM positive definite and obeying the
//     triangle inequalities), no link flatter than min_thickness_m (the Cholesky pivots of
//     J = U U^T, U upper triangular, >= r_min^2 m: nested LMIs), the COM box as linear
//     inequalities lo m <= m c <= hi m; friction amplitudes >= 0, offsets and inertia terms in
//     their intervals. Cost:
//         sum_j w_j S_j(beta) + lambda sum_k ((beta_k - beta0_k) / scale_k)^2
//     beta0 = the config's values (the prior): the data fix only the base parameters; the
//     directions the data do not see stay at the prior, which also makes the problem strictly
//     convex (one optimum, found from any start by the barrier method).
//     scale: m_ref, m_ref L, m_ref L^2 per link (m_ref = max(config mass, 0.1 kg), L = the
//     link's box diagonal / 2), 1 for s, 0.1 Nm s/rad for fv, fc's config level or 0.1 Nm.
//     lambda = prior_weight x sum_j n_j (the weighted data term is ~ sum_j n_j at the fit).
// COM box of link i (frame i): the box spanned by the origins of frame i and frame i+1 (the
// flange for the last link) in frame i, widened by com_margin_m on every side (the housing's
// radius around its axes: 0.1 m by default, the published Panda COMs lie within 0.07 m).
#pragma once

#include "log/log_v1.hpp"
#include "model/inertial_regressor.hpp"
#include "model/robot_model.hpp"
#include "tools/ffmodel/lab/differentiate.hpp"

#include <Eigen/Dense>
#include <string>
#include <vector>

namespace ff::ffmodel {

enum class FrictionForm { keep, scale, coulomb_viscous };
// "keep" / "scale" / "coulomb-viscous"; false on an unknown name.
bool parse_friction_form(const std::string& text, FrictionForm* out);
const char* friction_form_name(FrictionForm f) noexcept;

struct RigidBodyOptions {
  FrictionForm friction = FrictionForm::scale;
  bool offsets = true;            // a sensor bias per joint (current_offset or torque_offset)
  double prior_weight = 1e-4;     // lambda / sum_j n_j
  double com_margin_m = 0.1;
  int max_iterations = 1000;     // Newton steps of the physical fit (lab/convex_fit.hpp)
  double rank_tol = 1e-8;         // relative |r_kk| of the pivoted QR below which a column is dependent
  double weight_exponent = 2.0;   // w_j = 1 / sigma_j^k (2: noise weighting; 0: none)
  double min_thickness_m = 0.002; // no link flatter than this: the Cholesky pivots of J >= r^2 m (strict consistency)
  // A signed inertia term j ddq per joint (the vocabulary's inertia effect, docs/lab-effects.md),
  // fitted with the links and bounded as the bounds table bounds it: -kInertiaMinFraction x the
  // config's smallest M_jj over the fitted rows <= j <= kInertiaMaxFactor x its mean M_jj.
  bool inertia = false;
};

struct LinkBox {
  Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero();
  bool contains(const Eigen::Vector3d& c) const noexcept {
    return (c.array() >= lo.array()).all() && (c.array() <= hi.array()).all();
  }
};
LinkBox link_box(const model::Model& m, int link, double margin_m);

// Physical consistency of one link: mass > 0, inertia about the COM positive definite, its
// principal moments obeying the triangle inequalities (each <= the sum of the other two),
// COM inside the box.
struct PhysicalCheck {
  bool mass_positive = false;
  bool inertia_positive_definite = false;
  bool triangle_inequalities = false;
  bool com_in_box = false;
  Eigen::Vector3d principal_kg_m2 = Eigen::Vector3d::Zero();  // ascending
  bool ok() const noexcept { return mass_positive && inertia_positive_definite && triangle_inequalities && com_in_box; }
  std::string why() const;  // "" when ok
};
PhysicalCheck check_physical(const model::LinkInertia& l, const LinkBox& box);

struct JointFrictionFit {
  double scale = 1.0;           // scale form
  double fc_Nm = 0.0;           // coulomb_viscous form
  double fv_Nm_s_per_rad = 0.0;  // scale: added viscous; coulomb_viscous: the viscous term
  double offset_Nm = 0.0;       // on top of the config's offset (current logs: / Kt into i0)
  double inertia_kg_m2 = 0.0;   // RigidBodyOptions::inertia: j, on top of the config's inertia effect
};

struct ParameterInfo {
  std::string name;  // "link3.mcx", "joint2.scale", ...
  bool identifiable = true;
  std::string combination;  // not identifiable: "= 0.5 link3.m - ..." of the independent columns ("" = no effect at all)
};

struct RigidBodyFit {
  FrictionForm form = FrictionForm::scale;
  bool offsets = false;
  bool inertia = false;
  std::size_t equations = 0;
  std::vector<std::size_t> rows_per_joint;
  int params = 0;
  int rank = 0;
  std::vector<ParameterInfo> parameters;
  std::vector<double> weight;  // w_j = 1/sigma_j^2
  // Base parameters b = base_map beta (rank x params: 1 at each independent column, the
  // dependent columns' coefficients elsewhere): what the log determines. Their unconstrained
  // estimate and standard error (weighted LS, residual variance from the fit).
  Eigen::MatrixXd base_map;
  Eigen::VectorXd base_ls, base_std_error;
  // Unconstrained LS (reference).
  std::vector<model::LinkInertia> links_ls;
  std::vector<PhysicalCheck> checks_ls;
  std::vector<double> rmse_fit_ls_Nm;
  // Physical fit.
  std::vector<model::LinkInertia> links;
  std::vector<LinkBox> boxes;
  std::vector<PhysicalCheck> checks;
  std::vector<JointFrictionFit> friction;
  std::vector<double> rmse_fit_before_Nm, rmse_fit_after_Nm;  // on the fitted rows
  int iterations = 0;  // Newton steps of the physical fit
  double cost_start = 0.0, cost_end = 0.0;  // at the prior and at the fit
  bool converged = false;    // the duality gap reached its tolerance within max_iterations
  double duality_gap = 0.0;  // cost_end - the optimum <= this (lab/convex_fit.hpp)
  model::Model fitted;  // the config's model with the fitted links and friction
  // inertia: per joint the fitted model's smallest M_jj + j over the log (the bounds table: > 0).
  std::vector<double> inertia_min_kg_m2;
};

// Throws CliError(2) when the log has too few moving rows or a friction form does not fit
// the config (with the reason).
RigidBodyFit identify_rigid_body(const model::Model& m, const log::Log& fit_log, const RigidBodyOptions& options);

// The rows [begin, end) of a log as a log of their own; ddq is differentiated again over
// derived again within the part (lab::ensure_ddq with `ddq`) unless `keep_ddq` (the file had a
// ddq column).
log::Log slice_log(const log::Log& lg, std::size_t begin, std::size_t end, bool keep_ddq, const lab::DdqFilter& ddq);
// True when the log file's header names a ddq column (then slices keep it, as compare would).
bool log_file_has_ddq(const std::string& path);

// Splices the links' mass_kg, com_m and inertia_kg_m2 of joints[i].link into the text
// (comments and layout kept). Throws CliError(1) naming a missing key.
std::string splice_links(const std::string& text, const std::string& file,
                         const std::vector<model::LinkInertia>& links);

// The whole result into the config text: links (splice_links) and the friction of the form
// (table sets and effect parameters in place, new viscous / coulomb / current_offset /
// torque_offset effects appended), comments and layout kept.
std::string write_rigid_body(const std::string& text, const std::string& file, const model::Model& m,
                             const RigidBodyFit& fit);

}  // namespace ff::ffmodel
