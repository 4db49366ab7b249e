// Log format v1 (docs/design.md "Log format v1"): reader and writer. Not RT (tool side only).
//
// File layout
//   # forcefree log v1          <- optional format line; another version is rejected
//   # rate_hz: 1000             <- "# key: value" metadata, collected into Log::meta
//   # any other comment         <- ignored (a '#' line may appear anywhere)
//   t_s,q1_rad,...              <- exactly one header line
//   0.001,0.5,...               <- one row per sample, comma separated
//
// Columns, joints numbered from 1 (N inferred from the contiguous q1..qN, or checked
// against ReadOptions::expected_joints):
//   required   t_s, q{j}_rad, dq{j}_rad_s, and one effort per joint: i{j}_A (motor current)
//              or tau{j}_Nm (measured joint torque); mixing the two is an error
//   optional   ddq{j}_rad_s2, temp{j}_C, tau_cmd{j}_Nm, tau_ext{j}_Nm (all joints or none),
//              mode (text), seq (integer);
//              estimates (forcefreed's recorder, issue 11): tau_ext_est{j}_Nm and its +- band
//              tau_ext_band{j}_Nm (each all joints or none) and the flange wrench
//              f_ext_est_{x,y,z}_N, m_ext_est_{x,y,z}_Nm (all six or none); logs without them
//              (older recordings, e.g. without the band) read as before
//   unknown columns are ignored (listed in Log::ignored_columns) and not parsed.
// Time stamps may be irregular; equal consecutive time stamps are allowed (sample-and-hold),
// decreasing ones are an error.
//
// Numbers are parsed with std::from_chars (locale-independent), must consume the whole
// field (surrounding blanks are trimmed) and must be finite. Lines may end in "\n" or "\r\n";
// blank lines are skipped.
//
// Errors are LogError with file, 1-based line, 1-based column (field number) and the column
// name; what() reads "FILE:LINE:COL: message (column 'NAME')". Problems of the header as a
// whole (missing columns, which are all listed) and of the file (empty, no header, no data
// rows) report column 1 and no name; a row with too many fields reports the first extra
// field; I/O errors report line 0 ("FILE: message"). With ReadOptions::skip_bad_rows, a bad
// data row is skipped and counted instead (header errors are always fatal).
//
// Memory: the file is read (pread) in pieces into one buffer (ReadOptions::release_chunk_bytes)
// and parsed straight into column-major vectors, one per column the analysis uses (doubles;
// unknown and unrequested optional columns are not stored). 600 000 rows x 6 joints with q,
// dq, i, temp = 25 columns is 120 MB. read_log_v1 parses a large file in parts at the same time
// (ReadOptions::threads), joined in file order: the result, errors included, is that of one
// pass.
#pragma once

#include <cstdint>
#include <cstdio>
#include <map>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace ff::log {

enum class EffortKind { current_A, torque_Nm };

// "A" or "Nm": the unit named once in ffmodel's JSON ("effort_unit").
std::string_view effort_unit(EffortKind kind) noexcept;

class LogError : public std::runtime_error {
 public:
  LogError(std::string file, std::size_t line, std::size_t column, std::string column_name,
           std::string message);
  const std::string& file() const noexcept { return file_; }
  std::size_t line() const noexcept { return line_; }      // 1-based; 0 = whole file
  std::size_t column() const noexcept { return column_; }  // 1-based field number; 0 = none
  const std::string& column_name() const noexcept { return column_name_; }
  const std::string& message() const noexcept { return message_; }

 private:
  std::string file_;
  std::size_t line_;
  std::size_t column_;
  std::string column_name_;
  std::string message_;
};

// One sample-major table turned column-major. Per-joint groups are indexed [joint-1][row];
// an absent optional group is an empty outer vector.
struct Log {
  std::string file;
  int joints = 0;
  std::size_t rows = 0;
  EffortKind effort_kind = EffortKind::current_A;

  std::vector<double> t_s;
  std::vector<std::vector<double>> q_rad;
  std::vector<std::vector<double>> dq_rad_s;
  std::vector<std::vector<double>> effort;      // i{j}_A or tau{j}_Nm, see effort_kind
  std::vector<std::vector<double>> ddq_rad_s2;  // optional
  std::vector<std::vector<double>> temp_C;      // optional
  std::vector<std::vector<double>> tau_cmd_Nm;  // optional
  std::vector<std::vector<double>> tau_ext_Nm;  // optional (simulation truth)
  std::vector<std::vector<double>> tau_ext_est_Nm;  // optional (the daemon's estimate)
  std::vector<std::vector<double>> tau_ext_band_Nm;  // optional: its +- band (friction uncertainty)
  std::vector<std::vector<double>> wrench_est;  // optional: [0..5] = Fx, Fy, Fz [N], Mx, My, Mz [Nm]
  std::vector<std::uint16_t> mode;              // optional: index into mode_names per row
  std::vector<std::string> mode_names;          // distinct mode strings in order of appearance
  std::vector<std::int64_t> seq;                // optional

  std::map<std::string, std::string> meta;  // "# key: value" lines (key and value trimmed)
  std::vector<std::string> ignored_columns;  // unknown header columns

  std::size_t skipped_rows = 0;          // only with skip_bad_rows
  std::vector<std::string> skip_reasons;  // the first ReadOptions::max_skip_reasons, "F:L:C: ..."

  bool has_ddq() const noexcept { return !ddq_rad_s2.empty(); }
  bool has_temp() const noexcept { return !temp_C.empty(); }
  bool has_tau_cmd() const noexcept { return !tau_cmd_Nm.empty(); }
  bool has_tau_ext() const noexcept { return !tau_ext_Nm.empty(); }
  bool has_tau_ext_est() const noexcept { return !tau_ext_est_Nm.empty(); }
  bool has_tau_ext_band() const noexcept { return !tau_ext_band_Nm.empty(); }
  bool has_wrench_est() const noexcept { return !wrench_est.empty(); }
  bool has_mode() const noexcept { return !mode.empty(); }
  bool has_seq() const noexcept { return !seq.empty(); }

  // meta["rate_hz"] parsed as a positive number, else 0.
  double meta_number(const std::string& key) const noexcept;
};

struct ReadOptions {
  int expected_joints = 0;       // 0: infer from the header; else a mismatch is an error
  bool skip_bad_rows = false;    // skip and count bad data rows instead of failing
  std::size_t max_skip_reasons = 5;
  // Optional groups to store when present (memory = what the analysis needs).
  bool load_ddq = true;
  bool load_temp = true;
  bool load_tau_cmd = true;
  bool load_tau_ext = true;
  bool load_ext_est = true;  // tau_ext_est{j}_Nm, tau_ext_band{j}_Nm and the wrench columns
  bool load_mode = true;
  bool load_seq = true;
  // read_log_v1 only: the file is read in pieces of this many bytes into a buffer that is
  // reused (a longer line grows it), so the resident file data stays bounded. 0: 1 MiB.
  std::size_t release_chunk_bytes = std::size_t{1} << 20;
  // read_log_v1 only: a file of several MB is cut into up to this many parts (at line ends)
  // parsed on as many threads. 0: one per hardware thread; 1: one pass. skip_bad_rows reads
  // in one pass.
  std::size_t threads = 0;
};

// Reads a log file. Throws LogError (also for I/O errors, line 0).
Log read_log_v1(const std::string& path, const ReadOptions& options = {});

// Parses log text already in memory; `file` is used in messages only.
Log parse_log_v1(std::string_view text, const std::string& file, const ReadOptions& options = {});

// Which columns a LogWriter emits. Effort columns follow effort_kind.
struct LogColumns {
  int joints = 0;
  EffortKind effort_kind = EffortKind::current_A;
  bool ddq = false;
  bool temp = false;
  bool tau_cmd = false;
  bool tau_ext = false;
  bool tau_ext_est = false;  // tau_ext_est{j}_Nm
  bool tau_ext_band = false;  // tau_ext_band{j}_Nm
  bool wrench_est = false;   // f_ext_est_{x,y,z}_N, m_ext_est_{x,y,z}_Nm
  bool mode = false;
  bool seq = false;
};

// One row for LogWriter::write. Every span enabled in LogColumns must hold `joints` values.
struct LogRow {
  double t_s = 0.0;
  std::span<const double> q_rad;
  std::span<const double> dq_rad_s;
  std::span<const double> effort;
  std::span<const double> ddq_rad_s2;
  std::span<const double> temp_C;
  std::span<const double> tau_cmd_Nm;
  std::span<const double> tau_ext_Nm;
  std::span<const double> tau_ext_est_Nm;
  std::span<const double> tau_ext_band_Nm;
  std::span<const double> wrench_est;  // 6 values
  std::string_view mode;  // must not contain ',', '\r', '\n'
  std::int64_t seq = 0;
};

// Streams a v1 log to a FILE* it does not own: writes "# forcefree log v1", one
// "# key: value" line per metadata entry and the header at construction, then one line per
// write(). Numbers are written like printf "%.9g" (std::to_chars, general, 9 significant
// digits), so a value read back equals strtod of its %.9g text. Throws std::invalid_argument
// on a row whose sizes do not match the columns, std::runtime_error on a write error.
class LogWriter {
 public:
  LogWriter(std::FILE* out, const LogColumns& columns,
            const std::map<std::string, std::string>& meta = {});
  void write(const LogRow& row);
  std::size_t rows_written() const noexcept { return rows_; }
  const LogColumns& columns() const noexcept { return columns_; }
  std::string header() const;  // the header line without newline

 private:
  std::FILE* out_;
  LogColumns columns_;
  std::size_t rows_ = 0;
  std::string line_;
};

}  // namespace ff::log
