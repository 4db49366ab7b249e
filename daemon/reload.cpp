#include "daemon/reload.hpp"

#include "config/robot_loader.hpp"
#include "daemon/cycle.hpp"

#include <cstdio>
#include <thread>

namespace ff::daemon {

namespace {
std::string number(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.9g", v);
  return b;
}
}  // namespace

Reloader::Reloader(ControlCycle& cycle, std::string config_path, model::RobotDescription running,
                   std::chrono::milliseconds answer_timeout, std::function<void()> wait_step)
    : cycle_(cycle),
      path_(std::move(config_path)),
      running_(std::move(running)),
      timeout_(answer_timeout),
      wait_step_(std::move(wait_step)) {
  if (!wait_step_) wait_step_ = [] { std::this_thread::sleep_for(std::chrono::milliseconds(1)); };
}

Reloader::~Reloader() {
  // A model still offered was never taken: it is ours. (One taken and not yet answered
  // belongs to the cycle, which deletes what it runs.)
  delete cycle_.model_exchange().withdraw();
  ModelExchange::Outcome o{};
  LoadedModel* back = nullptr;
  if (cycle_.model_exchange().answered(o, back)) delete back;
}

std::string Reloader::incompatibility(const model::RobotDescription& a, const model::RobotDescription& b) {
  if (a.name != b.name) return "the robot name changed ('" + a.name + "' -> '" + b.name + "')";
  if (a.joints.size() != b.joints.size())
    return "the joint count changed (" + std::to_string(a.joints.size()) + " -> " + std::to_string(b.joints.size()) + ")";
  for (std::size_t j = 0; j < a.joints.size(); ++j) {
    const model::JointDescription &x = a.joints[j], &y = b.joints[j];
    const std::string who = "joint " + std::to_string(j + 1) + " (" + x.name + "): ";
    auto differs = [&](const char* what, double u, double v) -> std::string {
      return u == v ? std::string() : who + what + " changed (" + number(u) + " -> " + number(v) + ")";
    };
    if (x.name != y.name) return who + "the name changed to '" + y.name + "'";
    for (const std::string& d :
         {differs("drive node_id", x.node_id, y.node_id), differs("drive encoder_counts_per_rev", x.encoder_counts_per_rev, y.encoder_counts_per_rev),
          differs("drive gear_ratio", x.gear_ratio, y.gear_ratio), differs("drive polarity", x.polarity, y.polarity),
          differs("drive kt_joint_Nm_per_A", x.kt_joint_Nm_per_A, y.kt_joint_Nm_per_A),
          differs("drive rated_current_A", x.rated_current_A, y.rated_current_A),
          differs("pos_min_rad", x.pos_min_rad, y.pos_min_rad), differs("pos_max_rad", x.pos_max_rad, y.pos_max_rad),
          differs("speed_max_rad_s", x.speed_max_rad_s, y.speed_max_rad_s)})
      if (!d.empty()) return d;
  }
  return {};
}

std::unique_ptr<LoadedModel> Reloader::prepare(const std::string& path, const model::RobotDescription& running,
                                               std::string* error) {
  const config::LoadResult r = config::load_robot_file(path);
  if (!r.robot) {
    *error = config::format_errors(r.errors);
    while (!error->empty() && error->back() == '\n') error->pop_back();
    return nullptr;
  }
  std::string err;
  std::optional<model::Model> m = model::Model::build(*r.robot, &err);
  if (!m) {
    *error = path + ": " + err;
    return nullptr;
  }
  if (std::string why = incompatibility(running, *r.robot); !why.empty()) {
    *error = path + ": " + why + ": the drives and the pendant were set up with the running values; restart forcefreed";
    return nullptr;
  }
  auto out = std::make_unique<LoadedModel>(LoadedModel{*r.robot, std::move(*m), model::TeachSettings{}});
  out->teach = model::TeachSettings::from_model(out->model);
  return out;
}

bool Reloader::reload(std::string* message) {
  std::lock_guard<std::mutex> lock(mu_);
  std::string err;
  std::unique_ptr<LoadedModel> next = prepare(path_, running_, &err);
  if (!next) {
    *message = err;
    return false;
  }
  const model::RobotDescription description = next->description;
  ModelExchange& x = cycle_.model_exchange();
  LoadedModel* offered = next.release();
  if (!x.offer(offered)) {  // cannot happen: reloads are serialised and always collect their answer
    delete offered;
    *message = "a reload is already in progress";
    return false;
  }
  ModelExchange::Outcome outcome{};
  LoadedModel* back = nullptr;
  const auto until = std::chrono::steady_clock::now() + timeout_;
  bool got = false;
  while (!(got = x.answered(outcome, back)) && std::chrono::steady_clock::now() < until) wait_step_();
  if (!got) {
    if (LoadedModel* never = x.withdraw()) {
      delete never;
      *message = "the control cycle did not take the new model within " + std::to_string(timeout_.count()) +
                 " ms (is it running?); the running model is kept";
      return false;
    }
    // Taken in the meantime: the cycle answers in the same step.
    const auto grace = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (!(got = x.answered(outcome, back)) && std::chrono::steady_clock::now() < grace) wait_step_();
    if (!got) {
      *message = "the control cycle took the new model but did not answer (is it stalled?)";
      return false;
    }
  }
  if (outcome != ModelExchange::Outcome::accepted) {
    delete back;  // the offered model, handed back
    Status st;
    const bool have = cycle_.status().load(st);
    *message = "reload is allowed in disabled or hold only (mode " +
               std::string(have ? mode_name(st.last.mode) : std::string_view("unknown")) + "); the running model is kept";
    return false;
  }
  delete back;  // the replaced model (null: the start-up model, main's)
  running_ = description;
  double payload_kg = description.payload.mass_kg;
  std::size_t effects = 0;
  for (const auto& j : description.joints) effects += j.effects.size();
  *message = path_ + ": " + description.name + ", " + std::to_string(description.joints.size()) + " joints, payload " +
             number(payload_kg) + " kg, " + std::to_string(effects) + " friction effects: running";
  return true;
}

}  // namespace ff::daemon
