// The candidate machinery shared by diagnose and add (internal to the lab): the regressor
// columns of every vocabulary effect a joint lacks, built from model::effect_regressor /
// linear_part (model/effects.hpp: each effect's formula exists once), the re-fitted columns of
// the joint's existing friction, per-fold least-squares accumulators and the nested
// cross-validation. The physical forms are those of docs/lab-effects.md:
//  - hysteresis replaces the joint's Coulomb term (target = residual + the Coulomb term);
//  - torque_constant scales only what is converted through Kt (not a friction table in A);
//  - position_ripple's period is searched continuously down to 1.25 repeats in the travel.
// Not RT.
#pragma once

#include "model/effects.hpp"
#include "model/robot_model.hpp"
#include "tools/ffmodel/lab/least_squares.hpp"
#include "tools/ffmodel/lab/predict.hpp"

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace ff::ffmodel::lablib::detail {

inline constexpr int kFoldsDetail = 5;  // == kFolds (diagnose.hpp)

// Columns of the existing linear friction parameters of one joint (re-fitted jointly by add):
// table fc, fv, fb, ft (those non-zero in some set), and the linear parameters of the joint's
// torque effects. Values in Nm per unit parameter (table parameters in table units), times
// effort_per_Nm at use.
struct BaseColumn {
  enum Kind { table_fc, table_fv, table_fb, table_ft, effect_linear } kind;
  int effect_index = -1;  // effect_linear
  int k = 0;              // index into linear_part
  std::string effect;     // vocabulary name it belongs to
  std::string name;
};
std::vector<BaseColumn> base_columns(const model::JointFriction& f);
// Lower bounds of the base deltas (table fc, fv >= 0 in every set; effect parameters >= their
// catalogue minimum).
std::vector<double> base_lower(const model::JointFriction& f, const std::vector<BaseColumn>& base);

struct JointView {
  const model::Model* m = nullptr;
  const log::Log* lg = nullptr;
  const Prediction* p = nullptr;
  int j = 0;
  double epn = 1.0;  // effort per Nm
  std::vector<BaseColumn> base;
  std::size_t stride = 1;                                  // rows used: every stride-th
  const std::vector<std::vector<double>>* load = nullptr;  // C dq + G [joint][row / load_stride]
  std::size_t load_stride = 1;
  model::EffectInput input(std::size_t r) const;           // the row's effect input
};
void fill_base(const JointView& v, std::size_t r, double* out);

// One shape of a candidate: fills its columns for a row.
struct Shape {
  std::string label;
  std::map<std::string, double> fixed;  // shape parameters, catalogue names
  std::function<void(std::size_t, double*)> fill;
};
struct CandidateDef {
  model::EffectKind kind;
  int ncols = 0;
  std::vector<double> lower;  // per candidate column
  std::vector<Shape> shapes;
  // Added to the residual before the fit (hysteresis: the Coulomb term it replaces), effort
  // units; empty: none.
  std::function<double(std::size_t)> y_add;
  // add: base columns this candidate replaces (hysteresis: table fc) are dropped.
  bool replaces_coulomb = false;
  // Catalogue parameters from the shape and the fitted column coefficients.
  std::function<std::map<std::string, double>(const Shape&, const double*)> params;
};

// Coulomb level the joint's model has (table |fc| at the row's temperature + sign(v) coulomb
// effects), Nm.
double coulomb_level_Nm(const model::JointFriction& f, const model::EffectInput& in);

// Candidate definitions for a joint. `skipped` collects the effects not tried and why.
// dense: the finer shape grids of add; with_base: add's joint fit with the base columns.
std::vector<CandidateDef> candidate_defs(const JointView& v, std::vector<std::string>* skipped,
                                         std::vector<std::shared_ptr<std::vector<double>>>* storage,
                                         std::optional<model::EffectKind> only = std::nullopt, bool dense = false,
                                         bool with_base = false);

// C dq + G at the rows used (every stride-th, [row / stride]); empty when the prediction has it.
std::vector<std::vector<double>> load_columns(const model::Model& m, const log::Log& lg, const Prediction& p,
                                              std::size_t stride);
void load_of(JointView& v, const Prediction& p, const std::vector<std::vector<double>>& own, std::size_t stride);
// The payload regressor (rnea.hpp, mass and first moment: 4 columns) at every stride-th row,
// [(row / stride) * joints * 4 + j * 4 + k], Nm.
std::vector<double> payload_columns(const model::Model& m, const log::Log& lg, std::size_t stride = 1);

struct Evaluated {
  double ss_after = 0.0;  // held-out, nested shape selection
  int best_shape = 0;     // on the full data
  Eigen::VectorXd theta;  // full-data fit at best_shape
  lab::LsResult full;
};
std::vector<double> lower_bounds(const JointView& v, const std::vector<double>& cand);
// Per-fold accumulators of [base | shape columns] against residual (+ y_add), moving rows only.
// Folds are contiguous time blocks; interleaved: kInterleavedBlocks blocks dealt to the folds
// in turn (every fold then holds every part of a speed-stepped experiment, so that a re-fitted
// table is not scored on speeds its training folds never had).
inline constexpr std::size_t kInterleavedBlocks = 100;
std::vector<lab::LsAccumulator> fold_accumulators(const JointView& v, int ncols,
                                                  const std::function<void(std::size_t, double*)>* fill,
                                                  bool with_base = true,
                                                  const std::function<double(std::size_t)>* y_add = nullptr,
                                                  bool interleaved = false);
lab::LsAccumulator merged(const std::vector<lab::LsAccumulator>& folds, int except);
// Nested CV over shapes: for each held-out fold the shape is chosen by training RSS.
Evaluated evaluate(const std::vector<std::vector<lab::LsAccumulator>>& per_shape, const std::vector<double>& lower);
double ss_of(const std::vector<lab::LsAccumulator>& folds);
std::size_t rows_of(const std::vector<lab::LsAccumulator>& folds);
// Fewest moving rows per held-out fold on average, and in the training rows of any fold, for a
// score (fewer: diagnose refuses to score; an empty training set would read as "explained 1.000").
inline constexpr std::size_t kMinRowsPerFold = 200;
std::size_t max_fold_rows(const std::vector<lab::LsAccumulator>& folds);

}  // namespace ff::ffmodel::lablib::detail
