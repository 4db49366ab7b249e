// A DriveIo backed by the in-process plant (model::PlantSim) for unit tests of the cycle:
// lockstep like ffsim (one plant period per cycle), torque targets act from the next cycle
// (CiA 301 synchronous RPDO), brakes hold while a drive is not enabled, enabling takes a
// few cycles like the CiA 402 power state machine, and a drive can be made silent or made
// to report events (EMCY, ...) through pop_event().
#pragma once

#include "daemon/drive_io.hpp"
#include "model/plant.hpp"

namespace ff::daemon::testing {

class PlantDriveIo : public DriveIo {
 public:
  explicit PlantDriveIo(model::PlantSim& plant, std::chrono::nanoseconds period = std::chrono::milliseconds(1))
      : plant_(plant), period_(period) {
    for (int j = 0; j < plant_.truth().joints(); ++j) plant_.set_brake(j, true);
  }
  int joints() const noexcept override { return plant_.truth().joints(); }

  DriveIoStatus read(std::array<JointActual, kJ>& out, std::int64_t) noexcept override {
    const model::PlantMeasurement m = plant_.measure();
    for (int j = 0; j < joints(); ++j) {
      JointActual& a = out[j];
      if (silent_[j]) {
        a.fresh = false;
        ++a.missed;
        continue;
      }
      a.fresh = true;
      a.missed = 0;
      a.q_rad = m.q_rad[j];
      a.dq_rad_s = m.dq_rad_s[j];
      a.current_A = m.current_A[j];
      a.temp_C = m.temperature_C[j];
      a.temp_valid = true;
      a.enabled = enabled_cycles_[j] >= kEnableCycles && !dropped_[j];
      a.fault = fault_[j];
      a.state = a.enabled ? 5 : 1;
    }
    return {};
  }

  DriveIoStatus write(const std::array<double, kJ>& tau_Nm, PowerRequest power) noexcept override {
    for (int j = 0; j < joints(); ++j) {
      if (power == PowerRequest::fault_reset) fault_[j] = false;
      const bool enable = power == PowerRequest::enable && !fault_[j];
      enabled_cycles_[j] = enable ? enabled_cycles_[j] + 1 : 0;
      const bool on = enabled_cycles_[j] >= kEnableCycles && !dropped_[j];
      plant_.set_brake(j, !on);
      if (command_model_) {
        plant_.set_current_command(j, on ? tau_Nm[j] / command_model_->joint(j).kt_joint_Nm_per_A : 0.0);
      } else {
        plant_.set_torque_command(j, on ? tau_Nm[j] : 0.0);
      }
      last_tau_[j] = tau_Nm[j];
    }
    plant_.step(period_);
    return {};
  }

  bool pop_event(DriveEvent& out) noexcept override {
    if (events_head_ == events_tail_) return false;
    out = events_[events_head_++ % events_.size()];
    return true;
  }
  // Queued for the cycle's next pop_event() (no more than 64 pending).
  void report(const DriveEvent& e) { events_[events_tail_++ % events_.size()] = e; }

  // Torque targets become current commands through this model's Kt, as the CiA 402 master
  // scales them (per mille of Kt x rated current) and the drive turns them into current: a
  // wrong Kt in the robot file then delivers the wrong torque, as on ffsim and real drives.
  // Default (null): the torque is applied as commanded.
  void command_through(const model::Model* m) { command_model_ = m; }
  void set_silent(int j, bool s) { silent_[j] = s; }
  void set_fault(int j, bool f) { fault_[j] = f; }
  // The drive leaves Operation enabled without a Fault (drive-side quick stop / disable):
  // it reports Switch on disabled and its brake engages.
  void set_dropped(int j, bool d) { dropped_[j] = d; }
  double last_tau(int j) const { return last_tau_[j]; }
  static constexpr int kEnableCycles = 3;

 private:
  model::PlantSim& plant_;
  std::chrono::nanoseconds period_;
  const model::Model* command_model_ = nullptr;
  std::array<int, kJ> enabled_cycles_{};
  std::array<bool, kJ> silent_{}, fault_{}, dropped_{};
  std::array<double, kJ> last_tau_{};
  std::array<DriveEvent, 64> events_{};
  std::size_t events_head_ = 0, events_tail_ = 0;
};

}  // namespace ff::daemon::testing
