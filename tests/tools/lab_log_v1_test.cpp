// Tests of log/log_v1: round trip through LogWriter, every rejection reason with
// its exact line and column, skip_bad_rows, and robustness on random bytes.
#include "log/log_v1.hpp"
#include "tests/support/fifo_without_writer.hpp"

#include <gtest/gtest.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <future>
#include <chrono>
#include <random>
#include <string>
#include <vector>

namespace {

using ff::log::EffortKind;
using ff::log::Log;
using ff::log::LogColumns;
using ff::log::LogError;
using ff::log::LogRow;
using ff::log::LogWriter;
using ff::log::parse_log_v1;
using ff::log::read_log_v1;
using ff::log::ReadOptions;

// The value a %.9g text of x reads back as.
double via_g9(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.9g", x);
  return std::strtod(buf, nullptr);
}

LogError expect_error(const std::string& text, const ReadOptions& opt = {}) {
  try {
    parse_log_v1(text, "mem.csv", opt);
  } catch (const LogError& e) {
    return e;
  }
  ADD_FAILURE() << "expected a LogError for:\n" << text;
  return LogError("", 0, 0, "", "");
}

std::filesystem::path temp_path(const std::string& name) {
  // Unique per process: ctest runs test cases in parallel processes.
  return std::filesystem::temp_directory_path() / (name + "." + std::to_string(::getpid()));
}

// 2 joints, current effort: "# forcefree log v1" is line 1, the header line 2, rows from 3.
const std::string kHeader2 = "# forcefree log v1\nt_s,q1_rad,q2_rad,dq1_rad_s,dq2_rad_s,i1_A,i2_A\n";

TEST(LogV1, round_trip_through_writer_reads_back_every_value_exactly) {
  const auto path = temp_path("ff_lab_roundtrip.csv");
  std::FILE* f = std::fopen(path.c_str(), "w");
  ASSERT_NE(f, nullptr);
  LogColumns cols;
  cols.joints = 3;
  cols.effort_kind = EffortKind::current_A;
  cols.ddq = cols.temp = cols.tau_cmd = cols.tau_ext = cols.mode = cols.seq = true;
  const std::size_t rows = 1000;
  std::mt19937_64 rng(1);
  std::normal_distribution<double> nd(0.0, 3.0);
  std::vector<std::vector<double>> expect(cols.joints * 7 + 1);
  {
    LogWriter w(f, cols, {{"rate_hz", "1000"}, {"robot", "test arm"}});
    std::vector<double> v(7 * 3);
    for (std::size_t i = 0; i < rows; ++i) {
      for (auto& x : v) x = nd(rng) * std::pow(10.0, static_cast<double>(i % 7) - 3.0);
      LogRow r;
      r.t_s = 0.001 * static_cast<double>(i) + 1e-7 * std::abs(nd(rng));
      r.q_rad = std::span<const double>(v).subspan(0, 3);
      r.dq_rad_s = std::span<const double>(v).subspan(3, 3);
      r.effort = std::span<const double>(v).subspan(6, 3);
      r.ddq_rad_s2 = std::span<const double>(v).subspan(9, 3);
      r.temp_C = std::span<const double>(v).subspan(12, 3);
      r.tau_cmd_Nm = std::span<const double>(v).subspan(15, 3);
      r.tau_ext_Nm = std::span<const double>(v).subspan(18, 3);
      r.mode = i < 500 ? "hold" : "teach";
      r.seq = static_cast<std::int64_t>(i) + 42;
      w.write(r);
      expect[0].push_back(via_g9(r.t_s));
      for (std::size_t k = 0; k < v.size(); ++k) expect[k + 1].push_back(via_g9(v[k]));
    }
    EXPECT_EQ(w.rows_written(), rows);
  }
  std::fclose(f);

  const Log log = read_log_v1(path.string());
  std::filesystem::remove(path);
  EXPECT_EQ(log.rows, rows);
  EXPECT_EQ(log.joints, 3);
  EXPECT_EQ(log.effort_kind, EffortKind::current_A);
  EXPECT_EQ(log.meta.at("rate_hz"), "1000");
  EXPECT_EQ(log.meta.at("robot"), "test arm");
  EXPECT_EQ(log.meta.at("format"), "forcefree log v1");
  EXPECT_DOUBLE_EQ(log.meta_number("rate_hz"), 1000.0);
  ASSERT_TRUE(log.has_ddq() && log.has_temp() && log.has_tau_cmd() && log.has_tau_ext());
  ASSERT_TRUE(log.has_mode() && log.has_seq());
  const std::vector<const std::vector<std::vector<double>>*> groups = {
      &log.q_rad, &log.dq_rad_s, &log.effort, &log.ddq_rad_s2, &log.temp_C, &log.tau_cmd_Nm,
      &log.tau_ext_Nm};
  for (std::size_t i = 0; i < rows; ++i) {
    ASSERT_EQ(log.t_s[i], expect[0][i]) << "row " << i;
    for (std::size_t g = 0; g < groups.size(); ++g) {
      for (std::size_t j = 0; j < 3; ++j) {
        ASSERT_EQ((*groups[g])[j][i], expect[1 + g * 3 + j][i]) << "row " << i << " group " << g;
      }
    }
    ASSERT_EQ(log.seq[i], static_cast<std::int64_t>(i) + 42);
    ASSERT_EQ(log.mode_names[log.mode[i]], i < 500 ? "hold" : "teach");
  }
  EXPECT_EQ(log.mode_names.size(), 2u);
  EXPECT_EQ(log.skipped_rows, 0u);
}

TEST(LogV1, writer_header_for_torque_logs_uses_tau_columns) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  LogColumns cols;
  cols.joints = 2;
  cols.effort_kind = EffortKind::torque_Nm;
  LogWriter w(f, cols);
  EXPECT_EQ(w.header(), "t_s,q1_rad,q2_rad,dq1_rad_s,dq2_rad_s,tau1_Nm,tau2_Nm");
  const double v[2] = {1.0, 2.0};
  LogRow r;
  r.q_rad = v;
  r.dq_rad_s = v;
  r.effort = std::span<const double>(v, 1);  // wrong size
  EXPECT_THROW(w.write(r), std::invalid_argument);
  std::fclose(f);
}

TEST(LogV1, writer_refuses_what_the_reader_would_reject) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  LogColumns cols;
  cols.joints = 1;
  cols.mode = true;
  EXPECT_THROW(LogWriter(f, cols, {{"bad key", "x"}}), std::invalid_argument);
  EXPECT_THROW(LogWriter(f, cols, {{"key", "two\nlines"}}), std::invalid_argument);
  LogColumns none;
  EXPECT_THROW(LogWriter(f, none), std::invalid_argument);
  EXPECT_THROW(LogWriter(nullptr, cols), std::invalid_argument);
  LogWriter w(f, cols);
  const double one[1] = {1.0};
  const double nan[1] = {std::nan("")};
  LogRow r;
  r.q_rad = one;
  r.dq_rad_s = one;
  r.effort = nan;
  r.mode = "hold";
  EXPECT_THROW(w.write(r), std::invalid_argument);
  r.effort = one;
  r.mode = "a,b";
  EXPECT_THROW(w.write(r), std::invalid_argument);
  r.mode = "hold";
  w.write(r);
  EXPECT_EQ(w.rows_written(), 1u);
  std::fclose(f);
}

TEST(LogV1, parses_metadata_unknown_columns_crlf_and_blank_lines) {
  const std::string text =
      "# forcefree log v1\r\n# rate_hz: 1000\r\n# filter_Hz : 50 \r\n# just a comment\r\n"
      "t_s, q1_rad ,dq1_rad_s,extra_thing,tau1_Nm\r\n"
      "0,1,2,zzz,3\r\n\r\n"
      "0.001, 1.5 ,+2.5,,3.5\r\n"
      "# a comment between rows\n"
      "0.001,1e-3,-2,x,4";  // no final newline, equal time stamp allowed
  const Log log = parse_log_v1(text, "mem.csv");
  EXPECT_EQ(log.rows, 3u);
  EXPECT_EQ(log.joints, 1);
  EXPECT_EQ(log.effort_kind, EffortKind::torque_Nm);
  EXPECT_EQ(log.meta.at("filter_Hz"), "50");
  EXPECT_DOUBLE_EQ(log.meta_number("filter_Hz"), 50.0);
  ASSERT_EQ(log.ignored_columns.size(), 1u);
  EXPECT_EQ(log.ignored_columns[0], "extra_thing");
  EXPECT_EQ(log.q_rad[0], (std::vector<double>{1.0, 1.5, 1e-3}));
  EXPECT_EQ(log.dq_rad_s[0], (std::vector<double>{2.0, 2.5, -2.0}));
  EXPECT_EQ(log.effort[0], (std::vector<double>{3.0, 3.5, 4.0}));
  EXPECT_FALSE(log.has_ddq());
  EXPECT_FALSE(log.has_mode());
}

// A signed joint number is no joint: "ddq-0_rad_s2" once indexed joint 0 - 1 (fuzz_log_reader).
TEST(LogV1, a_column_with_a_signed_joint_number_is_an_unknown_column) {
  const Log log = parse_log_v1("t_s,q1_rad,dq1_rad_s,i1_A,ddq-0_rad_s2,q-5_rad\n0,1,2,3,4,5\n", "mem.csv");
  EXPECT_EQ(log.joints, 1);
  EXPECT_EQ(log.q_rad[0][0], 1.0);
  EXPECT_FALSE(log.has_ddq());
}

TEST(LogV1, accepts_a_byte_order_mark_and_rejects_double_signs) {
  const Log log = parse_log_v1("\xEF\xBB\xBFt_s,q1_rad,dq1_rad_s,i1_A\n0,+1,-2,3\n", "mem.csv");
  EXPECT_EQ(log.q_rad[0][0], 1.0);
  const LogError e = expect_error("t_s,q1_rad,dq1_rad_s,i1_A\n0,+-1,2,3\n");
  EXPECT_EQ(e.column(), 2u);
}

TEST(LogV1, unrequested_optional_groups_are_not_stored) {
  const std::string text = "t_s,q1_rad,dq1_rad_s,i1_A,temp1_C,seq\n0,1,2,3,40,7\n";
  ReadOptions opt;
  opt.load_temp = false;
  opt.load_seq = false;
  const Log log = parse_log_v1(text, "mem.csv", opt);
  EXPECT_FALSE(log.has_temp());
  EXPECT_FALSE(log.has_seq());
  const Log all = parse_log_v1(text, "mem.csv");
  ASSERT_TRUE(all.has_temp());
  EXPECT_EQ(all.temp_C[0][0], 40.0);
  EXPECT_EQ(all.seq[0], 7);
}

TEST(LogV1, rejects_missing_required_columns_listing_what_was_expected) {
  const LogError e = expect_error(
      "# forcefree log v1\nt_s,q1_rad,q2_rad,dq1_rad_s,i1_A,i2_A\n0,1,2,3,4,5\n");
  EXPECT_EQ(e.line(), 2u);
  EXPECT_EQ(e.column(), 1u);
  EXPECT_NE(e.message().find("missing required columns: dq2_rad_s"), std::string::npos) << e.what();
  EXPECT_NE(e.message().find("expected t_s, q{j}_rad, dq{j}_rad_s and i{j}_A or tau{j}_Nm"),
            std::string::npos)
      << e.what();
  EXPECT_EQ(std::string(e.what()).rfind("mem.csv:2:1: missing required columns", 0), 0u) << e.what();
}

TEST(LogV1, rejects_a_log_without_effort_or_time) {
  const LogError e = expect_error("q1_rad,dq1_rad_s\n1,2\n");
  EXPECT_EQ(e.line(), 1u);
  EXPECT_NE(e.message().find("t_s"), std::string::npos) << e.what();
  EXPECT_NE(e.message().find("i{j}_A or tau{j}_Nm"), std::string::npos) << e.what();
}

TEST(LogV1, rejects_a_row_with_too_few_fields_at_the_first_missing_column) {
  const LogError e = expect_error(kHeader2 + "0,1,2,3,4,5,6\n0.001,1,2,3,4,5\n");
  EXPECT_EQ(e.line(), 4u);
  EXPECT_EQ(e.column(), 7u);
  EXPECT_EQ(e.column_name(), "i2_A");
  EXPECT_NE(e.message().find("malformed row: 6 fields, the header has 7"), std::string::npos)
      << e.what();
}

TEST(LogV1, rejects_a_row_with_too_many_fields_after_the_last_column) {
  const LogError e = expect_error(kHeader2 + "0,1,2,3,4,5,6,7\n");
  EXPECT_EQ(e.line(), 3u);
  EXPECT_EQ(e.column(), 8u);
  EXPECT_EQ(e.column_name(), "");
  EXPECT_NE(e.message().find("8 fields"), std::string::npos) << e.what();
}

TEST(LogV1, rejects_non_numeric_values_naming_line_column_and_column_name) {
  const LogError e = expect_error(kHeader2 + "0,1,2,3,4,5,6\n0.001,1,2,abc,4,5,6\n");
  EXPECT_EQ(e.line(), 4u);
  EXPECT_EQ(e.column(), 4u);
  EXPECT_EQ(e.column_name(), "dq1_rad_s");
  EXPECT_EQ(std::string(e.what()),
            "mem.csv:4:4: not a number 'abc' (column 'dq1_rad_s')");
  // Trailing garbage after a number: the whole field must be consumed.
  const LogError e2 = expect_error(kHeader2 + "0,1,2,3,4,5,6.5x\n");
  EXPECT_EQ(e2.line(), 3u);
  EXPECT_EQ(e2.column(), 7u);
  // Empty field.
  const LogError e3 = expect_error(kHeader2 + "0,1,,3,4,5,6\n");
  EXPECT_EQ(e3.column(), 3u);
  EXPECT_NE(e3.message().find("empty field"), std::string::npos);
  // Decimal comma is not a number (locale-independent parsing).
  const LogError e4 = expect_error("t_s,q1_rad,dq1_rad_s,i1_A\n0,1 5,2,3\n");
  EXPECT_EQ(e4.column(), 2u);
}

TEST(LogV1, rejects_nan_inf_and_out_of_range_values) {
  for (const char* bad : {"nan", "NaN", "inf", "-inf", "Infinity"}) {
    const LogError e = expect_error(kHeader2 + "0,1,2,3,4," + bad + ",6\n");
    EXPECT_EQ(e.line(), 3u) << bad;
    EXPECT_EQ(e.column(), 6u) << bad;
    EXPECT_EQ(e.column_name(), "i1_A");
    EXPECT_NE(e.message().find("non-finite value"), std::string::npos) << e.what();
  }
  const LogError e = expect_error(kHeader2 + "0,1,2,3,4,1e400,6\n");
  EXPECT_EQ(e.column(), 6u);
  EXPECT_NE(e.message().find("out of range"), std::string::npos) << e.what();
}

TEST(LogV1, rejects_time_going_backwards_but_allows_equal_time_stamps) {
  const LogError e = expect_error(kHeader2 + "0,1,2,3,4,5,6\n0.002,1,2,3,4,5,6\n0.002,1,2,3,4,5,6\n"
                                             "0.001,1,2,3,4,5,6\n");
  EXPECT_EQ(e.line(), 6u);
  EXPECT_EQ(e.column(), 1u);
  EXPECT_EQ(e.column_name(), "t_s");
  EXPECT_NE(e.message().find("time goes backwards"), std::string::npos) << e.what();
}

TEST(LogV1, rejects_joint_count_mismatch_both_ways) {
  ReadOptions opt;
  opt.expected_joints = 1;
  const LogError more = expect_error(kHeader2 + "0,1,2,3,4,5,6\n", opt);
  EXPECT_EQ(more.line(), 2u);
  EXPECT_EQ(more.column(), 3u);
  EXPECT_EQ(more.column_name(), "q2_rad");
  EXPECT_NE(more.message().find("joint count mismatch"), std::string::npos) << more.what();
  opt.expected_joints = 3;
  const LogError fewer = expect_error(kHeader2 + "0,1,2,3,4,5,6\n", opt);
  EXPECT_EQ(fewer.line(), 2u);
  EXPECT_NE(fewer.message().find("missing required columns: q3_rad, dq3_rad_s, i3_A"),
            std::string::npos)
      << fewer.what();
  opt.expected_joints = 2;
  EXPECT_EQ(parse_log_v1(kHeader2 + "0,1,2,3,4,5,6\n", "mem.csv", opt).joints, 2);
}

TEST(LogV1, rejects_non_contiguous_joints_and_stray_joint_columns) {
  const LogError gap = expect_error("t_s,q1_rad,q3_rad,dq1_rad_s,dq3_rad_s,i1_A,i3_A\n0,1,2,3,4,5,6\n");
  EXPECT_NE(gap.message().find("q2_rad"), std::string::npos) << gap.what();
  const LogError stray = expect_error("t_s,q1_rad,dq1_rad_s,i1_A,temp2_C\n0,1,2,3,4\n");
  EXPECT_EQ(stray.column(), 5u);
  EXPECT_NE(stray.message().find("joint 2"), std::string::npos) << stray.what();
}

TEST(LogV1, rejects_mixed_effort_units_at_the_later_column) {
  const LogError e = expect_error("t_s,q1_rad,q2_rad,dq1_rad_s,dq2_rad_s,i1_A,tau2_Nm\n0,1,2,3,4,5,6\n");
  EXPECT_EQ(e.line(), 1u);
  EXPECT_EQ(e.column(), 7u);
  EXPECT_EQ(e.column_name(), "tau2_Nm");
  EXPECT_NE(e.message().find("mixed effort units"), std::string::npos) << e.what();
}

TEST(LogV1, rejects_incomplete_optional_groups_duplicates_and_other_versions) {
  const LogError inc = expect_error(
      "t_s,q1_rad,q2_rad,dq1_rad_s,dq2_rad_s,i1_A,i2_A,temp1_C\n0,1,2,3,4,5,6,7\n");
  EXPECT_EQ(inc.column(), 8u);
  EXPECT_NE(inc.message().find("temp2_C"), std::string::npos) << inc.what();
  const LogError dup = expect_error("t_s,q1_rad,dq1_rad_s,i1_A,q1_rad\n0,1,2,3,4\n");
  EXPECT_EQ(dup.column(), 5u);
  EXPECT_NE(dup.message().find("duplicate column (also column 2)"), std::string::npos);
  const LogError ver = expect_error("# forcefree log v2\nt_s,q1_rad,dq1_rad_s,i1_A\n0,1,2,3\n");
  EXPECT_EQ(ver.line(), 1u);
  EXPECT_NE(ver.message().find("unsupported log format"), std::string::npos);
}

// Issue 11: forcefreed's recorder logs the estimates; the reader knows them, and logs
// without them (every older log) read as before.
TEST(LogV1, estimate_columns_round_trip_and_logs_without_them_read_as_before) {
  std::string text;
  {
    char* buf = nullptr;
    std::size_t len = 0;
    std::FILE* f = ::open_memstream(&buf, &len);
    ASSERT_NE(f, nullptr);
    LogColumns cols;
    cols.joints = 2;
    cols.tau_ext_est = cols.tau_ext_band = cols.wrench_est = true;
    {
      LogWriter w(f, cols);
      EXPECT_EQ(w.header(),
                "t_s,q1_rad,q2_rad,dq1_rad_s,dq2_rad_s,i1_A,i2_A,tau_ext_est1_Nm,tau_ext_est2_Nm,"
                "tau_ext_band1_Nm,tau_ext_band2_Nm,"
                "f_ext_est_x_N,f_ext_est_y_N,f_ext_est_z_N,m_ext_est_x_Nm,m_ext_est_y_Nm,m_ext_est_z_Nm");
      const double q[2] = {0.1, 0.2}, tau[2] = {1.5, -2.5}, band[2] = {4.25, 0.5}, wr[6] = {10, -20, 30, 1, -2, 3};
      for (int i = 0; i < 3; ++i) {
        LogRow r;
        r.t_s = 0.001 * i;
        r.q_rad = r.dq_rad_s = r.effort = q;
        r.tau_ext_est_Nm = tau;
        r.tau_ext_band_Nm = band;
        r.wrench_est = wr;
        w.write(r);
      }
      LogRow bad;
      bad.q_rad = bad.dq_rad_s = bad.effort = q;
      bad.tau_ext_est_Nm = tau;
      bad.tau_ext_band_Nm = band;
      bad.wrench_est = std::span<const double>(wr, 3);
      EXPECT_THROW(w.write(bad), std::invalid_argument);
      LogRow no_band;  // the band enabled but not given: refused like any short group
      no_band.q_rad = no_band.dq_rad_s = no_band.effort = q;
      no_band.tau_ext_est_Nm = tau;
      no_band.wrench_est = wr;
      EXPECT_THROW(w.write(no_band), std::invalid_argument);
    }
    std::fclose(f);
    text.assign(buf, len);
    std::free(buf);
  }
  const Log log = parse_log_v1(text, "est.csv");
  ASSERT_TRUE(log.has_tau_ext_est());
  ASSERT_TRUE(log.has_wrench_est());  // six columns on a 2-joint log: not "joint 6"
  EXPECT_EQ(log.rows, 3u);
  EXPECT_EQ(log.tau_ext_est_Nm[1][2], -2.5);
  ASSERT_TRUE(log.has_tau_ext_band());
  ASSERT_EQ(log.tau_ext_band_Nm.size(), 2u);
  EXPECT_EQ(log.tau_ext_band_Nm[0][1], 4.25);
  EXPECT_EQ(log.tau_ext_band_Nm[1][2], 0.5);
  EXPECT_EQ(log.wrench_est[2][0], 30.0);
  EXPECT_EQ(log.wrench_est[5][1], 3.0);
  EXPECT_TRUE(log.ignored_columns.empty());
  // Not wanted: not stored.
  ReadOptions no;
  no.load_ext_est = false;
  const Log lean = parse_log_v1(text, "est.csv", no);
  EXPECT_FALSE(lean.has_tau_ext_est() || lean.has_tau_ext_band() || lean.has_wrench_est());
  EXPECT_TRUE(lean.ignored_columns.empty());  // known, just not stored
  // An old log: no estimate groups, nothing else changes.
  const Log old = parse_log_v1(kHeader2 + "0,1,2,3,4,5,6\n", "old.csv");
  EXPECT_FALSE(old.has_tau_ext_est() || old.has_tau_ext_band() || old.has_wrench_est());
  EXPECT_EQ(old.rows, 1u);
  // A recording from before the band column (estimate and wrench, no band) reads as it did.
  const Log pre_band = parse_log_v1(
      "t_s,q1_rad,dq1_rad_s,i1_A,tau_ext_est1_Nm,f_ext_est_x_N,f_ext_est_y_N,f_ext_est_z_N,m_ext_est_x_Nm,"
      "m_ext_est_y_Nm,m_ext_est_z_Nm\n0,1,2,3,4,5,6,7,8,9,10\n",
      "pre_band.csv");
  EXPECT_TRUE(pre_band.has_tau_ext_est());
  EXPECT_FALSE(pre_band.has_tau_ext_band());
  EXPECT_EQ(pre_band.tau_ext_est_Nm[0][0], 4.0);
  EXPECT_EQ(pre_band.wrench_est[5][0], 10.0);
  // Part of the band only: all joints or none (the name is not read as tau_ext{j}_Nm either).
  const LogError half = expect_error("t_s,q1_rad,q2_rad,dq1_rad_s,dq2_rad_s,i1_A,i2_A,tau_ext_band1_Nm\n0,1,2,3,4,5,6,7\n");
  EXPECT_EQ(half.column(), 8u);
  EXPECT_NE(half.message().find("tau_ext_band2_Nm"), std::string::npos) << half.what();
  // Part of the wrench only: all six or none.
  const LogError inc = expect_error("t_s,q1_rad,dq1_rad_s,i1_A,f_ext_est_x_N\n0,1,2,3,4\n");
  EXPECT_EQ(inc.column(), 5u);
  EXPECT_NE(inc.message().find("f_ext_est_y_N"), std::string::npos) << inc.what();
}

TEST(LogV1, rejects_empty_file_comment_only_file_and_header_only) {
  const LogError empty = expect_error("");
  EXPECT_EQ(empty.line(), 1u);
  EXPECT_EQ(empty.column(), 1u);
  EXPECT_NE(empty.message().find("empty file"), std::string::npos);
  const LogError comments = expect_error("# forcefree log v1\n# rate_hz: 1000\n");
  EXPECT_EQ(comments.line(), 3u);
  EXPECT_NE(comments.message().find("no header line"), std::string::npos);
  const LogError header_only = expect_error(kHeader2);
  EXPECT_EQ(header_only.line(), 3u);
  EXPECT_EQ(header_only.column(), 1u);
  EXPECT_NE(header_only.message().find("no data rows"), std::string::npos) << header_only.what();
}

TEST(LogV1, skip_bad_rows_counts_and_reports_the_first_reasons) {
  std::string text = kHeader2;
  text += "0,1,2,3,4,5,6\n";          // line 3 ok
  text += "0.001,1,2,x,4,5,6\n";      // line 4 bad value
  text += "0.002,1,2,3,4,5\n";        // line 5 too few
  text += "0.003,1,2,3,4,5,6\n";      // line 6 ok
  text += "0.0025,1,2,3,4,5,6\n";     // line 7 backwards
  text += "0.004,1,2,3,4,nan,6\n";    // line 8 non-finite
  text += "0.005,1,2,3,4,5,6\n";      // line 9 ok
  ReadOptions opt;
  opt.skip_bad_rows = true;
  opt.max_skip_reasons = 3;
  const Log log = parse_log_v1(text, "mem.csv", opt);
  EXPECT_EQ(log.rows, 3u);
  EXPECT_EQ(log.skipped_rows, 4u);
  ASSERT_EQ(log.skip_reasons.size(), 3u);
  EXPECT_EQ(log.skip_reasons[0].rfind("mem.csv:4:4: not a number 'x'", 0), 0u) << log.skip_reasons[0];
  EXPECT_EQ(log.skip_reasons[1].rfind("mem.csv:5:7: malformed row", 0), 0u) << log.skip_reasons[1];
  EXPECT_EQ(log.skip_reasons[2].rfind("mem.csv:7:1: time goes backwards", 0), 0u) << log.skip_reasons[2];
  EXPECT_EQ(log.t_s, (std::vector<double>{0.0, 0.003, 0.005}));
  // Header errors stay fatal; all rows bad is an error too.
  EXPECT_THROW(parse_log_v1("t_s,q1_rad\n0,1\n", "mem.csv", opt), LogError);
  const LogError none = expect_error(kHeader2 + "0,x,2,3,4,5,6\n", opt);
  EXPECT_NE(none.message().find("no valid data rows (1 skipped"), std::string::npos) << none.what();
}

TEST(LogV1, missing_file_is_a_log_error_with_the_path) {
  try {
    read_log_v1("/nonexistent/dir/log.csv");
    FAIL() << "expected LogError";
  } catch (const LogError& e) {
    EXPECT_EQ(e.line(), 0u);
    EXPECT_EQ(std::string(e.what()).rfind("/nonexistent/dir/log.csv: cannot open", 0), 0u) << e.what();
  }
}

using ff::test_support::returns_without_a_writer;

TEST(LogV1, a_fifo_is_refused_at_once_instead_of_waiting_for_a_writer) {
  const std::string fifo = (std::filesystem::temp_directory_path() /
                            ("ff_log_fifo_" + std::to_string(::getpid()) + ".csv")).string();
  ::unlink(fifo.c_str());
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::string what;
  EXPECT_TRUE(returns_without_a_writer(fifo, [&] {
    try {
      read_log_v1(fifo);
    } catch (const LogError& e) {
      what = e.what();
    }
  })) << "read_log_v1 blocked on a FIFO";
  ::unlink(fifo.c_str());
  EXPECT_NE(what.find("not a regular file (a FIFO)"), std::string::npos) << what;
}

void write_file(const std::filesystem::path& path, const std::string& text) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
}

TEST(LogV1, file_reader_equals_text_parser_with_page_release_and_handles_empty_files) {
  // A few hundred kB read in 4 kB pieces: lines cross the pieces, the reader must see every byte.
  std::string text = "# forcefree log v1\n# rate_hz: 1000\nt_s,q1_rad,dq1_rad_s,i1_A,mode\n";
  for (int i = 0; i < 20000; ++i) {
    text += std::to_string(0.001 * i) + "," + std::to_string(std::sin(i * 0.01)) + "," +
            std::to_string(i % 97) + ".25," + std::to_string(-i) + "e-3," +
            (i % 3 == 0 ? "teach" : "hold") + "\n";
  }
  const auto path = temp_path("ff_lab_release.csv");
  write_file(path, text);
  ReadOptions opt;
  opt.release_chunk_bytes = 4096;
  const Log a = read_log_v1(path.string(), opt);
  const Log b = parse_log_v1(text, path.string());
  EXPECT_EQ(a.rows, 20000u);
  EXPECT_EQ(a.t_s, b.t_s);
  EXPECT_EQ(a.q_rad, b.q_rad);
  EXPECT_EQ(a.dq_rad_s, b.dq_rad_s);
  EXPECT_EQ(a.effort, b.effort);
  EXPECT_EQ(a.mode, b.mode);
  EXPECT_EQ(a.mode_names, b.mode_names);
  EXPECT_EQ(a.meta, b.meta);
  write_file(path, "");
  try {
    read_log_v1(path.string());
    FAIL() << "expected LogError";
  } catch (const LogError& e) {
    EXPECT_EQ(e.line(), 1u);
    EXPECT_NE(e.message().find("empty file"), std::string::npos);
  }
  std::filesystem::remove(path);
  EXPECT_THROW(read_log_v1(std::filesystem::temp_directory_path().string()), LogError);
}

TEST(LogV1, file_reader_takes_lines_longer_than_its_piece) {
  // 3000 ignored columns: header and rows of ~12 kB, read in 4 kB pieces.
  std::string head = "t_s,q1_rad,dq1_rad_s,i1_A";
  std::string tail;
  for (int c = 0; c < 3000; ++c) {
    head += ",x" + std::to_string(c);
    tail += ",1.5";
  }
  std::string text = head + "\n";
  for (int i = 0; i < 50; ++i) text += std::to_string(i) + ",0.5,-0.25," + std::to_string(i % 7) + tail + "\n";
  const auto path = temp_path("ff_lab_longlines.csv");
  write_file(path, text);
  ReadOptions opt;
  opt.release_chunk_bytes = 4096;
  const Log a = read_log_v1(path.string(), opt);
  const Log b = parse_log_v1(text, path.string());
  EXPECT_EQ(a.rows, 50u);
  EXPECT_EQ(a.t_s, b.t_s);
  EXPECT_EQ(a.effort, b.effort);
  EXPECT_EQ(a.ignored_columns.size(), 3000u);
  std::filesystem::remove(path);
}

// Numbers in every spelling the recorder, printf and hand edits produce: the reader's exact
// decimal fast path must give std::from_chars' value (bit for bit) or leave it to from_chars.
TEST(LogV1, numbers_read_exactly_as_from_chars_in_every_spelling) {
  std::vector<std::string> texts = {"0", "-0", "0.0", "-0.000", "5.", ".5", "-.5", "007", "1e22", "1e23", "1e-22",
                                    "1e-23", "9007199254740992", "9007199254740993", "9007199254740993e-5",
                                    "123456789012345678901", "0.000433382967", "5.92190144e-06", "1E+05",
                                    "2.2250738585072014e-308", "4.9e-324", "1.7976931348623157e308",
                                    "0.1", "0.30000000000000004", "3.14159265358979323846264338327950288"};
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> mant(-1.0, 1.0);
  std::uniform_int_distribution<int> ex(-30, 30);
  for (int i = 0; i < 20000; ++i) {
    char buf[64];
    const double x = mant(rng) * std::pow(10.0, ex(rng));
    switch (i % 6) {
      case 0: std::snprintf(buf, sizeof buf, "%.9g", x); break;
      case 1: std::snprintf(buf, sizeof buf, "%.17g", x); break;
      case 2: std::snprintf(buf, sizeof buf, "%g", x); break;
      case 3: std::snprintf(buf, sizeof buf, "%.3f", x); break;
      case 4: std::snprintf(buf, sizeof buf, "%.12e", x); break;
      default: std::snprintf(buf, sizeof buf, "%.15g", x); break;
    }
    texts.emplace_back(buf);
  }
  std::string text = "t_s,q1_rad,dq1_rad_s,i1_A\n";
  for (std::size_t i = 0; i < texts.size(); ++i) text += "0," + texts[i] + ",0,0\n";
  const Log log = parse_log_v1(text, "mem.csv");
  ASSERT_EQ(log.rows, texts.size());
  for (std::size_t i = 0; i < texts.size(); ++i) {
    double want = 0.0;
    const auto r = std::from_chars(texts[i].data(), texts[i].data() + texts[i].size(), want);
    ASSERT_EQ(r.ec, std::errc()) << texts[i];
    EXPECT_EQ(std::memcmp(&want, &log.q_rad[0][i], sizeof want), 0) << texts[i];
  }
}

// A log of `rows` rows (t, one joint, mode, seq) with comments inside the data.
std::string big_log(std::size_t rows) {
  std::string text = "# forcefree log v1\n# rate_hz: 1000\nt_s,q1_rad,dq1_rad_s,i1_A,mode,seq\n";
  text.reserve(rows * 48);
  char buf[160];
  for (std::size_t i = 0; i < rows; ++i) {
    if (i % 50000 == 7) text += "# note: " + std::to_string(i) + "\n";
    std::snprintf(buf, sizeof buf, "%.9g,%.9g,%.9g,%.9g,%s,%zu\n", 0.001 * static_cast<double>(i),
                  std::sin(0.001 * static_cast<double>(i)), std::cos(0.37 * static_cast<double>(i)), -1e-3 * static_cast<double>(i % 977),
                  i % 7 == 0 ? "teach" : (i > rows / 2 && i % 5 == 0 ? "playback" : "hold"), i);
    text += buf;
  }
  return text;
}

TEST(LogV1, reading_in_parts_equals_one_pass) {
  const std::string text = big_log(400000);  // ~16 MB: up to 4 parts
  const auto path = temp_path("ff_lab_parts.csv");
  write_file(path, text);
  ReadOptions one;
  one.threads = 1;
  const Log a = read_log_v1(path.string(), one);
  for (std::size_t parts : {2u, 3u, 4u}) {
    ReadOptions opt;
    opt.threads = parts;
    opt.release_chunk_bytes = 65536;
    const Log b = read_log_v1(path.string(), opt);
    EXPECT_EQ(b.rows, a.rows);
    EXPECT_EQ(b.t_s, a.t_s);
    EXPECT_EQ(b.q_rad, a.q_rad);
    EXPECT_EQ(b.dq_rad_s, a.dq_rad_s);
    EXPECT_EQ(b.effort, a.effort);
    EXPECT_EQ(b.mode, a.mode);
    EXPECT_EQ(b.mode_names, a.mode_names);
    EXPECT_EQ(b.seq, a.seq);
    EXPECT_EQ(b.meta, a.meta);
  }
  EXPECT_EQ(a.rows, 400000u);
  EXPECT_EQ(a.meta.at("note"), "350007");
  std::filesystem::remove(path);
}

// An error anywhere (a bad field, time going backwards inside a part or exactly where a part
// begins) is reported as one pass reports it: same line, column and message.
TEST(LogV1, reading_in_parts_reports_the_first_error_of_the_file) {
  const std::string good = big_log(250000);  // ~10 MB: two parts
  // Offsets of the data lines, to break the rows around where the second part begins.
  const std::size_t data = good.find('\n', good.find("t_s,")) + 1;
  std::vector<std::size_t> starts;
  for (std::size_t at = data; at < good.size(); at = good.find('\n', at) + 1) starts.push_back(at);
  const std::size_t cut = good.find('\n', data + (good.size() - data) / 2) + 1;
  const std::size_t mid = static_cast<std::size_t>(std::lower_bound(starts.begin(), starts.end(), cut) - starts.begin());
  const auto path = temp_path("ff_lab_parts_err.csv");
  auto errors_of = [&](const std::string& text) {
    write_file(path, text);
    std::vector<std::string> out;
    for (std::size_t threads : {1u, 2u}) {
      ReadOptions opt;
      opt.threads = threads;
      try {
        read_log_v1(path.string(), opt);
        out.emplace_back("no error");
      } catch (const LogError& e) {
        out.push_back(std::to_string(e.line()) + ":" + std::to_string(e.column()) + ":" + e.message());
      }
    }
    return out;
  };
  for (std::size_t row : {std::size_t{10}, mid - 1, mid, mid + 1, starts.size() - 3}) {
    // The row's time stamp before the previous row's.
    std::string back = good;
    const std::size_t comma = back.find(',', starts[row]);
    back.replace(starts[row], comma - starts[row], "0.0001");
    const auto e1 = errors_of(back);
    EXPECT_EQ(e1[0], e1[1]) << "row " << row;
    EXPECT_NE(e1[0].find("time goes backwards"), std::string::npos) << e1[0];
    // A bad number in the row, and one more later in the file.
    std::string bad = good;
    bad.insert(bad.find(',', starts[row]) + 1, "x");
    bad.insert(bad.find(',', starts[starts.size() - 2]) + 1, "y");
    const auto e2 = errors_of(bad);
    EXPECT_EQ(e2[0], e2[1]) << "row " << row;
    EXPECT_NE(e2[0].find("not a number 'x"), std::string::npos) << e2[0];
  }
  std::filesystem::remove(path);
}

TEST(LogV1, never_crashes_on_random_bytes_or_mutated_logs) {
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_int_distribution<int> len(0, 400);
  const std::string alphabet = "0123456789.,-+eE#\n\r tq_dri sA:Nmnaf";
  std::uniform_int_distribution<std::size_t> pick(0, alphabet.size() - 1);
  const std::string valid = kHeader2 + "0,1,2,3,4,5,6\n0.001,1,2,3,4,5,6\n";
  for (int trial = 0; trial < 3000; ++trial) {
    std::string s;
    const int kind = trial % 3;
    if (kind == 0) {
      const int n = len(rng);
      for (int k = 0; k < n; ++k) s += static_cast<char>(byte(rng));
    } else if (kind == 1) {
      const int n = len(rng);
      for (int k = 0; k < n; ++k) s += alphabet[pick(rng)];
    } else {
      s = valid;
      const int edits = 1 + trial % 5;
      for (int k = 0; k < edits; ++k) {
        std::uniform_int_distribution<std::size_t> at(0, s.size() - 1);
        s[at(rng)] = static_cast<char>(byte(rng));
      }
    }
    for (bool skip : {false, true}) {
      ReadOptions opt;
      opt.skip_bad_rows = skip;
      try {
        const Log log = parse_log_v1(s, "fuzz.csv", opt);
        EXPECT_EQ(log.t_s.size(), log.rows);
        for (const auto& c : log.q_rad) EXPECT_EQ(c.size(), log.rows);
      } catch (const LogError& e) {
        EXPECT_FALSE(std::string(e.what()).empty());
      }
    }
  }
}

}  // namespace
