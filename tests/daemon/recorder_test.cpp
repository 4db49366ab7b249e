// daemon/recorder.hpp: every cycle lands in a log that the log reader accepts; a stalled
// recorder loses samples only visibly (counted, marked in the log); a fault writes the
// flight-recorder log.
#include "daemon/recorder.hpp"

#include "config/plant_loader.hpp"
#include "daemon/cycle.hpp"
#include "log/log_v1.hpp"
#include "cycle_rig.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include <sys/resource.h>

#include <csignal>
#include <filesystem>
#include <fstream>

namespace ff::daemon {
namespace {

using namespace std::chrono_literals;

struct Rig : testing::CycleRig {
  std::string dir;
  Rig() {
    const config::PlantDescription p = testing::load_plant("demo.yaml");
    start(p, model::VecJ::Zero(static_cast<int>(p.model.joints.size())));
    dir = std::filesystem::temp_directory_path() / ("ff-recorder-" + std::to_string(::getpid()) + "-" +
                                                    ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir);
  }
  ~Rig() override { std::filesystem::remove_all(dir); }
  void run(int n) {
    for (int i = 0; i < n; ++i) step();
  }
};

TEST(Recorder, every_cycle_is_in_the_log_and_the_log_reads_back) {
  Rig rig;
  Recorder rec(rig.cycle->telemetry(), *rig.model, rig.dir);
  std::string path;
  ASSERT_TRUE(rec.start(&path)) << path;
  constexpr int kCycles = 60000;  // one minute of 1 kHz cycles, drained as the thread would
  for (int k = 0; k < kCycles; k += 5) {
    rig.run(5);
    rec.drain();
  }
  std::string closed;
  ASSERT_TRUE(rec.stop(&closed));
  const RecorderStats st = rec.stats();
  EXPECT_EQ(st.rows, static_cast<std::uint64_t>(kCycles));
  EXPECT_EQ(st.dropped, 0u);
  EXPECT_EQ(rig.cycle->telemetry().dropped(), 0u);
  const log::Log l = log::read_log_v1(path);
  EXPECT_EQ(l.rows, static_cast<std::size_t>(kCycles));
  EXPECT_EQ(l.joints, 6);
  EXPECT_EQ(l.effort_kind, log::EffortKind::current_A);
  EXPECT_EQ(l.seq.back() - l.seq.front(), kCycles - 1);
  // Issue 11: the external-torque estimate and the flange wrench, every row, as the cycle
  // published them (the last row is the status's last sample, to the log's 9 digits).
  ASSERT_TRUE(l.has_tau_ext_est());
  ASSERT_TRUE(l.has_wrench_est());
  ASSERT_TRUE(l.has_tau_ext_band());  // the estimate's +- band, read by ffmodel compare
  ASSERT_EQ(l.tau_ext_est_Nm.size(), 6u);
  ASSERT_EQ(l.tau_ext_band_Nm.size(), 6u);
  ASSERT_EQ(l.wrench_est.size(), 6u);
  Status status;
  ASSERT_TRUE(rig.cycle->status().load(status));
  for (int j = 0; j < 6; ++j)
    EXPECT_NEAR(l.tau_ext_est_Nm[j].back(), status.last.tau_ext_est_Nm[j], 1e-7 * (1 + std::abs(status.last.tau_ext_est_Nm[j])));
  bool some_band = false;
  for (int j = 0; j < 6; ++j) {
    EXPECT_NEAR(l.tau_ext_band_Nm[j].back(), status.last.tau_ext_band_Nm[j], 1e-7 * (1 + status.last.tau_ext_band_Nm[j]));
    for (double b : l.tau_ext_band_Nm[j]) EXPECT_GE(b, 0.0) << "joint " << j + 1;
    some_band = some_band || status.last.tau_ext_band_Nm[j] > 0.0;
  }
  EXPECT_TRUE(some_band) << "a band of zero on every joint: the column would not show what it is for";
  // By the names ffmodel compare reads (tools/ffmodel/lab/external_score.cpp: tau_ext_band{j}_Nm).
  EXPECT_TRUE(l.ignored_columns.empty());
  {
    std::ifstream in(path);
    std::string line, header;
    while (std::getline(in, line))
      if (!line.empty() && line[0] != '#') {
        header = line;
        break;
      }
    for (int j = 1; j <= 6; ++j)
      EXPECT_NE(header.find(",tau_ext_band" + std::to_string(j) + "_Nm,"), std::string::npos) << header;
  }
  for (int i = 0; i < 6; ++i)
    EXPECT_NEAR(l.wrench_est[i].back(), status.last.wrench_est[i], 1e-7 * (1 + std::abs(status.last.wrench_est[i])));
}

TEST(Recorder, a_stalled_recorder_loses_samples_visibly_and_the_cycle_goes_on) {
  Rig rig;
  Recorder rec(rig.cycle->telemetry(), *rig.model, rig.dir);
  std::string path;
  ASSERT_TRUE(rec.start(&path));
  rig.run(100);
  rec.drain();
  rig.run(10000);  // no drain for 10 s: the 8192-sample ring overflows
  rec.drain();
  rig.run(100);
  rec.drain();
  std::string closed;
  rec.stop(&closed);
  const RecorderStats st = rec.stats();
  EXPECT_EQ(st.gaps, 1u);
  EXPECT_EQ(st.dropped, rig.cycle->telemetry().dropped());
  EXPECT_EQ(st.dropped, 10000u - 8192u);
  std::ifstream in(path);
  std::string line, gap;
  while (std::getline(in, line))
    if (line.rfind("# gap:", 0) == 0) gap = line;
  EXPECT_NE(gap.find("1808 samples lost"), std::string::npos) << gap;
  EXPECT_EQ(log::read_log_v1(path).rows, 100u + 8192u + 100u);  // the reader skips the mark
}

TEST(Recorder, a_fault_writes_the_flight_recorder_log) {
  Rig rig;
  Recorder rec(rig.cycle->telemetry(), *rig.model, rig.dir, 500);
  rig.run(1000);
  rec.drain();
  rig.io->set_silent(2, true);
  rig.run(10);
  rec.drain();
  const RecorderStats st = rec.stats();
  ASSERT_EQ(st.flight_logs, 1u);
  const log::Log l = log::read_log_v1(st.last_flight_log);
  EXPECT_EQ(l.rows, 500u);
}

// Review hole 11: a write error (here RLIMIT_FSIZE: EFBIG, as a full disk gives ENOSPC) ends
// the recording loudly: rows stop counting, recording false, failed with the error,
// failures() counted; and start() is refused while the folder lacks min_free_bytes.
TEST(Recorder, a_write_error_ends_the_recording_loudly_and_start_waits_for_space) {
  Rig rig;
  Recorder rec(rig.cycle->telemetry(), *rig.model, rig.dir, 2000, 0);
  std::string path;
  ASSERT_TRUE(rec.start(&path)) << path;
  rig.run(100);
  rec.drain();
  ASSERT_EQ(rec.stats().rows, 100u);
  // A 64 KiB file-size limit for this process from now on (SIGXFSZ ignored: write gives EFBIG).
  const auto old_handler = std::signal(SIGXFSZ, SIG_IGN);
  rlimit old{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old), 0);
  rlimit small = old;
  small.rlim_cur = 64 * 1024;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  for (int i = 0; i < 20; ++i) {  // 2000 rows x ~300 bytes: well past 64 KiB
    rig.run(100);
    rec.drain();
  }
  const RecorderStats failed = rec.stats();
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &old), 0);
  std::signal(SIGXFSZ, old_handler);
  EXPECT_FALSE(failed.recording);
  EXPECT_TRUE(failed.failed);
  EXPECT_EQ(rec.failures(), 1u);
  EXPECT_NE(failed.error.find("File too large"), std::string::npos) << failed.error;
  EXPECT_LT(failed.rows, 2100u);  // the rows after the error are not counted
  EXPECT_LE(failed.bytes, 64u * 1024u);
  // Nothing counts any more.
  rig.run(500);
  rec.drain();
  EXPECT_EQ(rec.stats().rows, failed.rows);
  std::string why;
  EXPECT_FALSE(rec.stop(&why));
  EXPECT_NE(why.find("failed"), std::string::npos) << why;
  // What was written before the error reads back, up to the last complete row.
  const log::Log l = log::read_log_v1(path, log::ReadOptions{.skip_bad_rows = true});
  EXPECT_GE(l.rows, 100u);
  // start(): refused while the folder has less than min_free_bytes free, allowed again after.
  rec.set_min_free_bytes(std::uint64_t{1} << 62);
  std::string refused;
  EXPECT_FALSE(rec.start(&refused));
  EXPECT_NE(refused.find("disk full"), std::string::npos) << refused;
  EXPECT_NE(refused.find("the last recording failed"), std::string::npos) << refused;
  rec.set_min_free_bytes(0);
  std::string again;
  ASSERT_TRUE(rec.start(&again)) << again;
  rig.run(100);
  rec.drain();
  EXPECT_EQ(rec.stats().rows, 100u);
  EXPECT_FALSE(rec.stats().failed);
}

}  // namespace
}  // namespace ff::daemon
