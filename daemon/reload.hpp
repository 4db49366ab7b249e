// Reloading the robot file while forcefreed runs: `ffctl reload` (the pendant's reload
// command) and SIGHUP. The model lab's loop ends here: ffmodel add writes the fitted file, the
// daemon takes it without a restart.
//
//   1. Off the RT thread (Reloader::prepare): the file is validated exactly like
//      `forcefreed --check` (config::load_robot_file, FILE:LINE:COL errors) and
//      model::Model::build; then it must be compatible with the running description: what the
//      other threads and the drives were set up with at start-up cannot change without a
//      restart (joint count and names, robot name, limits and speeds, the drive block: node id,
//      encoder counts, gear, polarity, Kt, rated current). The new model, its teaching
//      settings (model::TeachSettings::from_model: k, speed scale and static-friction methods
//      back to the file's) and the description are built here, with every allocation.
//   2. Hand-over (ModelExchange): an atomic pointer. The cycle looks at it once per step()
//      (after the commands, before supervision and the law) and swaps the model between two
//      cycles, only in disabled or hold; in any other mode it hands the new model back,
//      refused. No lock, no allocation on the RT thread: it exchanges pointers and copies the
//      trivially copyable TeachSettings.
//   3. The model the cycle no longer uses comes back the same way and is freed here, off the
//      RT thread (the start-up model belongs to main and is never freed by a reload).
// A refused reload (bad file, incompatible, wrong mode, no answer) leaves the running model
// untouched and says why; the message of a bad file holds its FILE:LINE:COL lines.
// In hold the gravity feed-forward switches to the new model at once (a step of the torque by
// the model's change, e.g. a payload's weight: that is the point of the reload).
#pragma once

#include "model/compensation.hpp"
#include "model/robot_description.hpp"
#include "model/robot_model.hpp"

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

namespace ff::daemon {

class ControlCycle;

// A model built off the RT thread, ready for the cycle.
struct LoadedModel {
  model::RobotDescription description;
  model::Model model;
  model::TeachSettings teach;
};

// The hand-over between one non-RT reloading thread (serialised by Reloader) and the cycle.
class ModelExchange {
 public:
  enum class Outcome : int { none = 0, accepted = 1, refused_mode = 2 };

  // Non-RT. false: a model is already offered (nothing changed).
  bool offer(LoadedModel* m) noexcept {
    LoadedModel* expected = nullptr;
    return offered_.compare_exchange_strong(expected, m, std::memory_order_acq_rel);
  }
  // Non-RT. The offered model if the cycle has not taken it yet (then it never will), else null.
  LoadedModel* withdraw() noexcept { return offered_.exchange(nullptr, std::memory_order_acq_rel); }
  // Non-RT. The cycle's answer, consumed once: accepted (back = the replaced model, null for
  // the start-up one) or refused_mode (back = the offered model). false: no answer yet.
  bool answered(Outcome& outcome, LoadedModel*& back) noexcept {
    const int o = outcome_.exchange(0, std::memory_order_acq_rel);
    if (o == 0) return false;
    outcome = static_cast<Outcome>(o);
    back = back_.exchange(nullptr, std::memory_order_acq_rel);
    return true;
  }

  // RT, the cycle only: the offered model or null (one relaxed load when nothing is offered).
  LoadedModel* take() noexcept {
    if (offered_.load(std::memory_order_relaxed) == nullptr) return nullptr;
    return offered_.exchange(nullptr, std::memory_order_acq_rel);
  }
  // RT, the cycle only, once per take() that returned a model.
  void answer(Outcome outcome, LoadedModel* back) noexcept {
    back_.store(back, std::memory_order_relaxed);
    outcome_.store(static_cast<int>(outcome), std::memory_order_release);
  }

 private:
  std::atomic<LoadedModel*> offered_{nullptr};
  std::atomic<LoadedModel*> back_{nullptr};
  std::atomic<int> outcome_{0};
};

// What the pendant server calls for `reload` (and main for SIGHUP). Any non-RT thread.
class ReloadControl {
 public:
  virtual ~ReloadControl() = default;
  // true: the cycle runs the file's model now (*message says what was loaded); false: refused,
  // the running model is kept (*message says why, FILE:LINE:COL for a bad file).
  virtual bool reload(std::string* message) = 0;
};

class Reloader : public ReloadControl {
 public:
  // running: the description of the model the cycle was built with. wait_step: called between
  // polls for the cycle's answer (default: sleep 1 ms; tests step the cycle), at most until
  // answer_timeout.
  Reloader(ControlCycle& cycle, std::string config_path, model::RobotDescription running,
           std::chrono::milliseconds answer_timeout = std::chrono::milliseconds(1000),
           std::function<void()> wait_step = nullptr);
  ~Reloader() override;
  Reloader(const Reloader&) = delete;
  Reloader& operator=(const Reloader&) = delete;

  bool reload(std::string* message) override;

  // Step 1 alone: the file validated, built and checked against `running`; null + *error.
  static std::unique_ptr<LoadedModel> prepare(const std::string& path, const model::RobotDescription& running,
                                              std::string* error);
  // What a reload may not change: empty if compatible, else the first difference.
  static std::string incompatibility(const model::RobotDescription& running, const model::RobotDescription& next);

  const std::string& config_path() const noexcept { return path_; }

 private:
  std::mutex mu_;
  ControlCycle& cycle_;
  std::string path_;
  model::RobotDescription running_;
  std::chrono::milliseconds timeout_;
  std::function<void()> wait_step_;
};

}  // namespace ff::daemon
