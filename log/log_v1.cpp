#include "log/log_v1.hpp"

#include "log/populate.hpp"
#include "log/side_by_side.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <atomic>
#include <bit>
#include <exception>
#include <memory>
#include <optional>
#include <set>
#include <system_error>
#include <thread>

namespace ff::log {

std::string_view effort_unit(EffortKind kind) noexcept {
  return kind == EffortKind::current_A ? "A" : "Nm";
}

namespace {

std::string format_what(const std::string& file, std::size_t line, std::size_t column,
                        const std::string& column_name, const std::string& message) {
  std::string s = file;
  if (line > 0) {
    s += ':' + std::to_string(line);
    if (column > 0) s += ':' + std::to_string(column);
  }
  s += ": " + message;
  if (!column_name.empty()) s += " (column '" + column_name + "')";
  return s;
}

}  // namespace

LogError::LogError(std::string file, std::size_t line, std::size_t column,
                   std::string column_name, std::string message)
    : std::runtime_error(format_what(file, line, column, column_name, message)),
      file_(std::move(file)),
      line_(line),
      column_(column),
      column_name_(std::move(column_name)),
      message_(std::move(message)) {}

double Log::meta_number(const std::string& key) const noexcept {
  auto it = meta.find(key);
  if (it == meta.end()) return 0.0;
  const std::string& v = it->second;
  double x = 0.0;
  auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), x);
  if (ec != std::errc() || p != v.data() + v.size() || !std::isfinite(x) || x <= 0.0) return 0.0;
  return x;
}

namespace {

constexpr std::string_view kFormatPrefix = "forcefree log v";

std::string_view trim(std::string_view s) noexcept {
  std::size_t b = 0;
  std::size_t e = s.size();
  while (b < e && (s[b] == ' ' || s[b] == '\t')) ++b;
  while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r')) --e;
  return s.substr(b, e - b);
}

// Printable excerpt of a field for messages (bounded, non-printable bytes escaped).
std::string excerpt(std::string_view s) {
  std::string out;
  const std::size_t n = std::min<std::size_t>(s.size(), 32);
  for (std::size_t k = 0; k < n; ++k) {
    const auto c = static_cast<unsigned char>(s[k]);
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    }
  }
  if (s.size() > n) out += "...";
  return out;
}

// Column groups of the header.
enum class Group : std::uint8_t {
  t, q, dq, ddq, current, torque, temp, tau_cmd, tau_ext, tau_ext_est, tau_ext_band, wrench_est, mode, seq, unknown
};

// The estimated flange wrench (arm-wide, six columns, all or none): index 1..6 as "joint".
constexpr std::string_view kWrenchColumns[] = {"f_ext_est_x_N",  "f_ext_est_y_N",  "f_ext_est_z_N",
                                               "m_ext_est_x_Nm", "m_ext_est_y_Nm", "m_ext_est_z_Nm"};

struct GroupPattern {
  Group group;
  std::string_view prefix;
  std::string_view suffix;
};

// Order matters only for readability: the joint number must be digits directly after the
// prefix, so "tau_cmd1_Nm" never matches "tau" + digits.
constexpr GroupPattern kPatterns[] = {
    {Group::q, "q", "_rad"},           {Group::dq, "dq", "_rad_s"},
    {Group::ddq, "ddq", "_rad_s2"},    {Group::current, "i", "_A"},
    {Group::torque, "tau", "_Nm"},     {Group::temp, "temp", "_C"},
    {Group::tau_cmd, "tau_cmd", "_Nm"}, {Group::tau_ext, "tau_ext", "_Nm"},
    {Group::tau_ext_est, "tau_ext_est", "_Nm"}, {Group::tau_ext_band, "tau_ext_band", "_Nm"},
};

std::string group_column(Group g, int joint) {
  if (g == Group::wrench_est) return std::string(kWrenchColumns[static_cast<std::size_t>(joint - 1)]);
  for (const auto& p : kPatterns) {
    if (p.group == g) return std::string(p.prefix) + std::to_string(joint) + std::string(p.suffix);
  }
  return {};
}

struct Classified {
  Group group = Group::unknown;
  int joint = 0;
};

Classified classify(std::string_view name) noexcept {
  if (name == "t_s") return {Group::t, 0};
  if (name == "mode") return {Group::mode, 0};
  if (name == "seq") return {Group::seq, 0};
  for (std::size_t k = 0; k < std::size(kWrenchColumns); ++k)
    if (name == kWrenchColumns[k]) return {Group::wrench_est, static_cast<int>(k) + 1};
  for (const auto& p : kPatterns) {
    if (name.size() <= p.prefix.size() + p.suffix.size()) continue;
    if (name.substr(0, p.prefix.size()) != p.prefix) continue;
    if (name.substr(name.size() - p.suffix.size()) != p.suffix) continue;
    const std::string_view digits =
        name.substr(p.prefix.size(), name.size() - p.prefix.size() - p.suffix.size());
    if (digits.empty() || digits.size() > 3 || digits[0] == '0') continue;
    int j = 0;
    auto [ptr, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), j);
    // Joints count from 1: "-0" and "-5" parse as integers too (fuzz_log_reader found "ddq-0").
    if (ec != std::errc() || ptr != digits.data() + digits.size() || j < 1) continue;
    return {p.group, j};
  }
  return {};
}

// Eight ASCII digits at p as their value (first digit most significant), or false. Byte-wise
// in a 64-bit word: the check is that each byte is 0x3 in the high nibble and stays so after
// adding 6 (low nibble <= 9); pairs, quads and the eight digits are then combined by three
// multiply-add steps (10, 100, 10^4) with masks, no carries between the lanes.
inline bool eight_digits(const char* p, std::uint64_t* out) noexcept {
  if constexpr (std::endian::native != std::endian::little) return false;  // lanes assume it
  std::uint64_t v = 0;
  std::memcpy(&v, p, sizeof v);
  constexpr std::uint64_t kHigh = 0xF0F0F0F0F0F0F0F0ull, kZeros = 0x3030303030303030ull;
  if ((v & kHigh) != kZeros || ((v + 0x0606060606060606ull) & kHigh) != kZeros) return false;
  std::uint64_t d = v - kZeros;                                   // bytes 0..9, first digit lowest
  d = ((d * 10) + (d >> 8)) & 0x00FF00FF00FF00FFull;              // 16-bit lanes: 2 digits
  d = ((d * 100) + (d >> 16)) & 0x0000FFFF0000FFFFull;            // 32-bit lanes: 4 digits
  *out = ((d * 10000) + (d >> 32)) & 0xFFFFFFFFull;               // 8 digits
  return true;
}

// The exact case of decimal-to-binary conversion (W. D. Clinger, "How to read floating point
// numbers accurately", PLDI 1990): a decimal m 10^e with integer m <= 2^53 and |e| <= 22 is
// m * 10^e or m / 10^-e in one IEEE operation, correctly rounded because both operands are
// exact doubles -- the value std::from_chars returns. Numbers written with %.9g (what
// LogWriter and most loggers write) are this case. Reads [-]digits[.digits][(e|E)[+|-]digits]
// from p and returns the end, or nullptr for anything else (the caller uses std::from_chars).
const char* parse_simple_double(const char* p, const char* end, double* out) noexcept {
  static constexpr double kPow10[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                      1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
  const bool neg = p != end && *p == '-';
  if (neg) ++p;
  std::uint64_t m = 0;  // kept below 10^19 (fits; larger ones go to from_chars)
  int exp10 = 0;
  bool any = false;
  // Digits into m, eight at a time where possible; `scale` counts them into exp10 (fraction).
  auto digits = [&](int scale) -> bool {
    std::uint64_t eight = 0;
    while (end - p >= 8 && eight_digits(p, &eight)) {
      if (m >= 10000000000ull) return false;
      m = m * 100000000ull + eight;
      exp10 -= 8 * scale;
      p += 8;
      any = true;
    }
    for (; p != end && static_cast<unsigned>(*p - '0') < 10; ++p) {
      if (m >= 1000000000000000000ull) return false;
      m = 10 * m + static_cast<unsigned>(*p - '0');
      exp10 -= scale;
      any = true;
    }
    return true;
  };
  if (!digits(0)) return nullptr;
  if (p != end && *p == '.') {
    ++p;
    if (!digits(1)) return nullptr;
  }
  if (!any) return nullptr;
  if (p != end && (*p == 'e' || *p == 'E')) {
    const char* q = p + 1;
    bool eneg = false;
    if (q != end && (*q == '+' || *q == '-')) eneg = *q++ == '-';
    if (q == end || static_cast<unsigned>(*q - '0') >= 10) return nullptr;
    int e = 0;
    for (; q != end && static_cast<unsigned>(*q - '0') < 10; ++q) {
      if (e > 1000) return nullptr;
      e = 10 * e + (*q - '0');
    }
    exp10 += eneg ? -e : e;
    p = q;
  }
  if (m > (std::uint64_t{1} << 53) || exp10 < -22 || exp10 > 22) return nullptr;
  const double x = static_cast<double>(m);
  const double v = exp10 < 0 ? x / kPow10[-exp10] : x * kPow10[exp10];
  *out = neg ? -v : v;
  return p;
}

enum class Dest : std::uint8_t { skip, number, mode, seq };

struct ColumnPlan {
  std::string name;
  Dest dest = Dest::skip;
  std::vector<double>* target = nullptr;  // Dest::number
  std::size_t slot = 0;                   // index into the row buffer
  Group group = Group::unknown;           // Dest::number: where target lives in a Log
  int joint = 0;
};

// A row-level problem: column index (0-based) and message.
struct RowIssue {
  std::size_t column;  // 0-based field index, or ncols for "extra fields"
  std::string message;
};

[[noreturn]] void throw_io(const std::string& file, const std::string& what, int err) {
  throw LogError(file, 0, 0, "", what + ": " + std::strerror(err));
}

// The lines of a log: a text in memory, or a byte range of a file read with pread into one
// buffer that is reused (the file is not mapped: on a virtualised host every first touch of
// a mapped page traps to the hypervisor, see populate.hpp; reading into a buffer that stays
// mapped costs a copy only). A line (without "\n" and one trailing "\r") stays valid until the
// next call. A line longer than the buffer grows it.
class LineReader {
 public:
  explicit LineReader(std::string_view text) : data_(text.data()), len_(text.size()), total_(text.size()) {
    if (text.substr(0, 3) == "\xEF\xBB\xBF") pos_ = 3;  // UTF-8 byte order mark
  }
  // Bytes [begin, end) of the open file fd (size total); begin 0 skips a byte order mark.
  LineReader(int fd, const std::string& file, std::uint64_t begin, std::uint64_t end, std::uint64_t total,
             std::size_t piece)
      : fd_(fd), file_(&file), total_(total), file_pos_(begin), end_(end), buf_(std::max<std::size_t>(piece, 4096)) {
    data_ = buf_.data();
    if (begin == 0) {
      refill();
      if (std::string_view(data_, len_).substr(0, 3) == "\xEF\xBB\xBF") pos_ = 3;
    }
  }

  bool next(std::string_view& line) {
    while (true) {
      const char* base = data_ + pos_;
      const std::size_t left = len_ - pos_;
      const void* nl = left ? std::memchr(base, '\n', left) : nullptr;
      if (nl || at_end()) {
        if (left == 0) return false;
        std::size_t n = nl ? static_cast<std::size_t>(static_cast<const char*>(nl) - base) : left;
        pos_ += n + (nl ? 1 : 0);
        if (n > 0 && base[n - 1] == '\r') --n;
        line = std::string_view(base, n);
        return true;
      }
      refill();
    }
  }

  std::uint64_t position() const noexcept { return fd_ < 0 ? pos_ : file_pos_ - (len_ - pos_); }
  std::uint64_t remaining() const noexcept { return (fd_ < 0 ? len_ : end_) - position(); }
  std::uint64_t total() const noexcept { return total_; }

 private:
  bool at_end() const noexcept { return fd_ < 0 || file_pos_ >= end_; }

  void refill() {
    if (pos_ > 0) {
      std::memmove(buf_.data(), buf_.data() + pos_, len_ - pos_);
      len_ -= pos_;
      pos_ = 0;
    }
    if (len_ == buf_.size()) buf_.resize(2 * buf_.size());
    data_ = buf_.data();
    const auto want = static_cast<std::size_t>(std::min<std::uint64_t>(buf_.size() - len_, end_ - file_pos_));
    ssize_t k = 0;
    do {
      k = ::pread(fd_, buf_.data() + len_, want, static_cast<off_t>(file_pos_));
    } while (k < 0 && errno == EINTR);
    if (k < 0) throw_io(*file_, "cannot read", errno);
    if (k == 0) {
      end_ = file_pos_;  // the file shrank: what was read is all there is
      return;
    }
    len_ += static_cast<std::size_t>(k);
    file_pos_ += static_cast<std::uint64_t>(k);
  }

  int fd_ = -1;
  const std::string* file_ = nullptr;
  const char* data_ = nullptr;
  std::size_t pos_ = 0;
  std::size_t len_ = 0;
  std::uint64_t total_ = 0;
  std::uint64_t file_pos_ = 0;
  std::uint64_t end_ = 0;
  std::vector<char> buf_;
};

// Where a number column of a given group and joint lives in a Log.
std::vector<double>* column_of(Log& log, Group g, int joint) noexcept {
  std::vector<std::vector<double>>* grp = nullptr;
  switch (g) {
    case Group::t: return &log.t_s;
    case Group::q: grp = &log.q_rad; break;
    case Group::dq: grp = &log.dq_rad_s; break;
    case Group::ddq: grp = &log.ddq_rad_s2; break;
    case Group::current: case Group::torque: grp = &log.effort; break;
    case Group::temp: grp = &log.temp_C; break;
    case Group::tau_cmd: grp = &log.tau_cmd_Nm; break;
    case Group::tau_ext: grp = &log.tau_ext_Nm; break;
    case Group::tau_ext_est: grp = &log.tau_ext_est_Nm; break;
    case Group::tau_ext_band: grp = &log.tau_ext_band_Nm; break;
    case Group::wrench_est: grp = &log.wrench_est; break;
    default: return nullptr;
  }
  return &(*grp)[static_cast<std::size_t>(joint - 1)];
}

class Parser {
 public:
  Parser(LineReader reader, const std::string& file, const ReadOptions& opt)
      : in_(std::move(reader)), file_(file), opt_(opt) {
    log_.file = file;
  }

  // A parser for a later part of the same file's data rows (after the header `head` read):
  // same columns, its own Log; line numbers count from the part's first line.
  Parser(const Parser& head, LineReader reader)
      : in_(std::move(reader)), file_(head.file_), opt_(head.opt_), in_parts_(true) {
    log_.file = head.log_.file;
    log_.joints = head.log_.joints;
    log_.effort_kind = head.log_.effort_kind;
    for (auto g : {&Log::q_rad, &Log::dq_rad_s, &Log::effort, &Log::ddq_rad_s2, &Log::temp_C, &Log::tau_cmd_Nm,
                   &Log::tau_ext_Nm, &Log::tau_ext_est_Nm, &Log::tau_ext_band_Nm, &Log::wrench_est})
      (log_.*g).resize((head.log_.*g).size());
    plan_ = head.plan_;
    for (auto& p : plan_)
      if (p.dest == Dest::number) p.target = column_of(log_, p.group, p.joint);
    t_column_ = head.t_column_;
    row_values_.resize(head.row_values_.size());
  }

  Log run() {
    read_preamble_and_header();
    read_rows();
    finish();
    return std::move(log_);
  }

  // read_log_v1: the header, then the data rows in `parts` byte ranges parsed at the same
  // time (the first by this parser, on the calling thread), joined in file order.
  Log run_parts(int fd, std::uint64_t total, std::size_t piece, std::size_t parts) {
    read_preamble_and_header();
    in_parts_ = true;
    const std::uint64_t data = in_.position();
    std::vector<std::uint64_t> cut = split_points(fd, data, total, parts);
    if (cut.size() <= 2) {
      read_rows();
      finish();
      return std::move(log_);
    }
    const std::size_t n = cut.size() - 1;
    auto reader = [&](std::size_t k) { return LineReader(fd, file_, cut[k], cut[k + 1], total, piece); };
    // 1. The data rows of each part (the lines the parse takes as rows), counted side by side:
    //    the columns get their final size and every part writes its rows in place.
    std::vector<std::size_t> base(n + 1, 0);
    {
      std::vector<std::size_t> rows(n, 0);
      rethrow_first(side_by_side(n, n, [&](std::size_t k) { rows[k] = count_rows(reader(k)); }));
      for (std::size_t k = 0; k < n; ++k) base[k + 1] = base[k] + rows[k];
    }
    const std::size_t total_rows = base[n];
    std::vector<std::vector<double>*> columns;
    for (auto& p : plan_)
      if (p.dest == Dest::number) columns.push_back(p.target);
    rethrow_first(side_by_side(columns.size(), n, [&](std::size_t c) {
      *columns[c] = populated_vector<double>(total_rows);
    }));
    // 2. The parts side by side (the first by this parser), each into rows [base k, base k+1).
    std::vector<std::unique_ptr<Parser>> rest;
    for (std::size_t k = 1; k < n; ++k) {
      rest.push_back(std::make_unique<Parser>(*this, reader(k)));
      rest.back()->write_in_place(plan_, base[k], base[k + 1]);
    }
    in_ = reader(0);
    write_in_place(plan_, 0, base[1]);
    const std::vector<std::exception_ptr> errors = side_by_side(n, n, [&](std::size_t k) {
      (k == 0 ? *this : *rest[k - 1]).read_rows();
    });
    // In file order: the first part's error, else a step back in time across the boundary,
    // else the next part's error (each part stops at its first error), ... as one pass would.
    if (errors[0]) std::rethrow_exception(errors[0]);
    if (log_.rows != base[1]) throw Reread{};  // the file changed under us
    for (std::size_t k = 1; k < n; ++k) {
      Parser& part = *rest[k - 1];
      const std::size_t lines = line_no_;
      // (A part that failed later still kept its first row: its columns may not be complete.)
      if (part.have_first_row_ && base[k] > 0 && part.first_t_ < log_.t_s[base[k] - 1]) {
        char buf[96];
        std::snprintf(buf, sizeof buf, "time goes backwards: t_s = %.9g after %.9g", part.first_t_,
                      log_.t_s[base[k] - 1]);
        fail(lines + part.first_row_line_, t_column_ + 1, plan_[t_column_].name, buf);
      }
      if (errors[k]) {
        try {
          std::rethrow_exception(errors[k]);
        } catch (const LogError& e) {
          if (e.line() == 0) throw;
          throw LogError(e.file(), e.line() + lines, e.column(), e.column_name(), e.message());
        }
      }
      if (part.log_.rows != base[k + 1] - base[k]) throw Reread{};
      append(part);
      line_no_ = lines + part.line_no_;
    }
    finish();
    return std::move(log_);
  }

  // Thrown where one pass must decide (read_log_v1 re-reads the file in one pass).
  struct Reread {};

 private:
  // Data rows in a reader's range: the lines read_rows parses (not empty, '#' or blank).
  static std::size_t count_rows(LineReader in) {
    std::size_t rows = 0;
    std::string_view line;
    while (in.next(line)) {
      if (line.empty() || line[0] == '#') continue;
      if (line[0] == ' ' || line[0] == '\t' || line[0] == '\r') {
        if (blank(line)) continue;
      }
      ++rows;
    }
    return rows;
  }

  // Rows go into the columns of `plan` (sized already), rows [begin, end) of them.
  void write_in_place(const std::vector<ColumnPlan>& plan, std::size_t begin, std::size_t end) {
    for (std::size_t c = 0; c < plan_.size(); ++c)
      if (plan_[c].dest == Dest::number) plan_[c].target = plan[c].target;
    in_place_ = true;
    place_next_ = begin;
    place_end_ = end;
  }

  // Part boundaries: `parts` near-equal byte ranges of [data, total), each cut just after a
  // newline; fewer when the data is short.
  std::vector<std::uint64_t> split_points(int fd, std::uint64_t data, std::uint64_t total, std::size_t parts) const {
    std::vector<std::uint64_t> cut{data};
    const std::uint64_t len = total - data;
    char buf[4096];
    for (std::size_t k = 1; k < parts; ++k) {
      std::uint64_t at = std::max(cut.back(), data + len / parts * k);
      bool found = false;
      while (!found && at < total) {
        ssize_t r = 0;
        do {
          r = ::pread(fd, buf, sizeof buf, static_cast<off_t>(at));
        } while (r < 0 && errno == EINTR);
        if (r < 0) throw_io(file_, "cannot read", errno);
        if (r == 0) break;
        const void* nl = std::memchr(buf, '\n', static_cast<std::size_t>(r));
        if (nl) {
          at += static_cast<std::uint64_t>(static_cast<const char*>(nl) - buf) + 1;
          found = true;
        } else {
          at += static_cast<std::uint64_t>(r);
        }
      }
      if (!found || at >= total) break;
      cut.push_back(at);
    }
    cut.push_back(total);
    return cut;
  }

  // Appends a later part's modes, seq and metadata (its numbers are in place); mode ids are
  // renumbered in order of first appearance over the whole file. Throws Reread when they would
  // exceed the 65535 a row can name: one pass finds the exact error row.
  void append(Parser& part) {
    Log& o = part.log_;
    std::vector<std::uint16_t> remap(o.mode_names.size());
    std::size_t names = log_.mode_names.size();
    for (std::size_t i = 0; i < o.mode_names.size(); ++i) {
      std::size_t id = 0;
      while (id < log_.mode_names.size() && log_.mode_names[id] != o.mode_names[i]) ++id;
      if (id == log_.mode_names.size()) id = names++;
      remap[i] = static_cast<std::uint16_t>(std::min<std::size_t>(id, 65535));
    }
    if (names > 65535) throw Reread{};
    for (std::size_t i = 0; i < o.mode_names.size(); ++i)
      if (remap[i] >= log_.mode_names.size()) log_.mode_names.push_back(std::move(o.mode_names[i]));
    for (std::uint16_t m : o.mode) log_.mode.push_back(remap[m]);
    log_.seq.insert(log_.seq.end(), o.seq.begin(), o.seq.end());
    for (auto& [k, v] : o.meta) log_.meta[k] = std::move(v);
    log_.rows += o.rows;
  }

  // Next line and its number.
  bool next_line(std::string_view& line) {
    if (!in_.next(line)) return false;
    ++line_no_;
    return true;
  }

  [[noreturn]] void fail(std::size_t line, std::size_t column, std::string column_name,
                         std::string message) const {
    throw LogError(file_, line, column, std::move(column_name), std::move(message));
  }

  static bool blank(std::string_view line) noexcept { return trim(line).empty(); }

  void comment(std::string_view line) {
    std::string_view body = trim(line.substr(1));
    if (body.substr(0, kFormatPrefix.size()) == kFormatPrefix) {
      const std::string_view version = trim(body.substr(kFormatPrefix.size()));
      if (version != "1") {
        fail(line_no_, 1, "",
             "unsupported log format '" + excerpt(body) + "' (this reader reads v1)");
      }
      log_.meta["format"] = std::string(body);
      return;
    }
    const std::size_t colon = body.find(':');
    if (colon == std::string_view::npos) return;
    const std::string_view key = trim(body.substr(0, colon));
    if (key.empty() || key.find_first_of(" \t") != std::string_view::npos) return;
    log_.meta[std::string(key)] = std::string(trim(body.substr(colon + 1)));
  }

  void read_preamble_and_header() {
    std::string_view line;
    bool have_header = false;
    while (next_line(line)) {
      if (!line.empty() && line[0] == '#') {
        comment(line);
        continue;
      }
      if (blank(line)) continue;
      have_header = true;
      break;
    }
    if (!have_header) {
      fail(line_no_ + 1, 1, "",
           in_.total() == 0 ? "empty file: expected a header line (t_s,q1_rad,...)"
                            : "no header line: expected a header line (t_s,q1_rad,...)");
    }
    header_line_ = line_no_;
    plan_header(line);
  }

  void plan_header(std::string_view line) {
    // Split the header.
    std::vector<std::string> names;
    {
      std::size_t b = 0;
      while (true) {
        const std::size_t c = line.find(',', b);
        names.emplace_back(trim(line.substr(b, c == std::string_view::npos ? line.npos : c - b)));
        if (c == std::string_view::npos) break;
        b = c + 1;
      }
    }
    const std::size_t ncols = names.size();
    std::vector<Classified> cls(ncols);
    std::map<std::string, std::size_t> seen;
    for (std::size_t c = 0; c < ncols; ++c) {
      if (names[c].empty()) {
        fail(header_line_, c + 1, "", "empty column name in the header");
      }
      auto [it, inserted] = seen.emplace(names[c], c);
      if (!inserted) {
        fail(header_line_, c + 1, names[c],
             "duplicate column (also column " + std::to_string(it->second + 1) + ")");
      }
      cls[c] = classify(names[c]);
    }

    // Joint count: contiguous q1..qN.
    std::set<int> q_joints;
    for (const auto& k : cls) {
      if (k.group == Group::q) q_joints.insert(k.joint);
    }
    int n = q_joints.empty() ? 0 : *q_joints.rbegin();
    if (opt_.expected_joints > 0) {
      if (n > opt_.expected_joints) {
        const std::size_t col = seen.at(group_column(Group::q, n));
        fail(header_line_, col + 1, names[col],
             "joint count mismatch: the header has joints up to " + std::to_string(n) +
                 ", expected " + std::to_string(opt_.expected_joints));
      }
      n = opt_.expected_joints;
    }
    // Effort kind.
    std::optional<std::size_t> first_i;
    std::optional<std::size_t> first_tau;
    for (std::size_t c = 0; c < ncols; ++c) {
      if (cls[c].group == Group::current && !first_i) first_i = c;
      if (cls[c].group == Group::torque && !first_tau) first_tau = c;
    }
    if (first_i && first_tau) {
      const std::size_t later = std::max(*first_i, *first_tau);
      fail(header_line_, later + 1, names[later],
           "mixed effort units: the header has both motor currents (" + names[*first_i] +
               ") and joint torques (" + names[*first_tau] + "); a log has one effort kind");
    }
    const Group effort_group = first_tau ? Group::torque : Group::current;
    log_.effort_kind = first_tau ? EffortKind::torque_Nm : EffortKind::current_A;

    // Missing required columns.
    std::vector<std::string> missing;
    if (!seen.count("t_s")) missing.emplace_back("t_s");
    const int n_check = std::max(n, 1);
    for (Group g : {Group::q, Group::dq}) {
      for (int j = 1; j <= n_check; ++j) {
        if (!seen.count(group_column(g, j))) missing.push_back(group_column(g, j));
      }
    }
    if (!first_i && !first_tau) {
      missing.emplace_back("i{j}_A or tau{j}_Nm");
    } else {
      for (int j = 1; j <= n_check; ++j) {
        if (!seen.count(group_column(effort_group, j)))
          missing.push_back(group_column(effort_group, j));
      }
    }
    if (!missing.empty()) {
      std::string list;
      for (const auto& m : missing) list += (list.empty() ? "" : ", ") + m;
      const std::string joints_text =
          n > 0 ? "j = 1.." + std::to_string(n) : std::string("j = 1..N (no q{j}_rad column found)");
      fail(header_line_, 1, "",
           "missing required columns: " + list +
               "; expected t_s, q{j}_rad, dq{j}_rad_s and i{j}_A or tau{j}_Nm for " + joints_text);
    }

    // Per-joint columns beyond N, and optional groups: all joints or none.
    for (std::size_t c = 0; c < ncols; ++c) {
      if (cls[c].joint > n && cls[c].group != Group::wrench_est) {
        fail(header_line_, c + 1, names[c],
             "column refers to joint " + std::to_string(cls[c].joint) + " but the log has joints 1.." +
                 std::to_string(n) + " (q1_rad..q" + std::to_string(n) + "_rad)");
      }
    }
    for (Group g : {Group::ddq, Group::temp, Group::tau_cmd, Group::tau_ext, Group::tau_ext_est, Group::tau_ext_band,
                    Group::wrench_est}) {
      int present = 0;
      for (const auto& k : cls) present += k.group == g ? 1 : 0;
      const int all = g == Group::wrench_est ? static_cast<int>(std::size(kWrenchColumns)) : n;
      if (present == 0 || present == all) continue;
      for (int j = 1; j <= all; ++j) {
        if (!seen.count(group_column(g, j))) {
          std::size_t col = 0;
          while (cls[col].group != g) ++col;
          fail(header_line_, col + 1, names[col],
               "incomplete column group: " + group_column(g, j) +
                   " is missing (optional per-joint columns must be given for all joints or none)");
        }
      }
    }

    // Allocate the groups that are present and wanted.
    log_.joints = n;
    const auto nj = static_cast<std::size_t>(n);
    auto want = [&](Group g) {
      switch (g) {
        case Group::t: case Group::q: case Group::dq: case Group::current: case Group::torque:
          return true;
        case Group::ddq: return opt_.load_ddq;
        case Group::temp: return opt_.load_temp;
        case Group::tau_cmd: return opt_.load_tau_cmd;
        case Group::tau_ext: return opt_.load_tau_ext;
        case Group::tau_ext_est: case Group::tau_ext_band: case Group::wrench_est: return opt_.load_ext_est;
        case Group::mode: return opt_.load_mode;
        case Group::seq: return opt_.load_seq;
        case Group::unknown: return false;
      }
      return false;
    };
    auto group_vec = [&](Group g) -> std::vector<std::vector<double>>* {
      switch (g) {
        case Group::q: return &log_.q_rad;
        case Group::dq: return &log_.dq_rad_s;
        case Group::ddq: return &log_.ddq_rad_s2;
        case Group::current: case Group::torque: return &log_.effort;
        case Group::temp: return &log_.temp_C;
        case Group::tau_cmd: return &log_.tau_cmd_Nm;
        case Group::tau_ext: return &log_.tau_ext_Nm;
        case Group::tau_ext_est: return &log_.tau_ext_est_Nm;
        case Group::tau_ext_band: return &log_.tau_ext_band_Nm;
        case Group::wrench_est: return &log_.wrench_est;
        default: return nullptr;
      }
    };
    for (std::size_t c = 0; c < ncols; ++c) {
      auto* v = group_vec(cls[c].group);
      if (v && want(cls[c].group) && v->empty())
        v->resize(cls[c].group == Group::wrench_est ? std::size(kWrenchColumns) : nj);
    }

    plan_.resize(ncols);
    std::size_t slots = 0;
    for (std::size_t c = 0; c < ncols; ++c) {
      ColumnPlan& p = plan_[c];
      p.name = names[c];
      const Group g = cls[c].group;
      if (g == Group::unknown) {
        log_.ignored_columns.push_back(names[c]);
        continue;
      }
      if (!want(g)) continue;
      if (g == Group::mode) {
        p.dest = Dest::mode;
        continue;
      }
      if (g == Group::seq) {
        p.dest = Dest::seq;
        continue;
      }
      p.dest = Dest::number;
      p.slot = slots++;
      p.group = g;
      p.joint = cls[c].joint;
      if (g == Group::t) {
        p.target = &log_.t_s;
        t_column_ = c;
      } else {
        p.target = &(*group_vec(g))[static_cast<std::size_t>(cls[c].joint - 1)];
      }
    }
    row_values_.resize(slots);
  }

  void reserve_for(std::size_t first_row_bytes) {
    const std::size_t left = (reserve_bytes_ ? reserve_bytes_ : static_cast<std::size_t>(in_.remaining())) + first_row_bytes;
    const std::size_t estimate = left / std::max<std::size_t>(first_row_bytes + 1, 1) * 21 / 20 + 16;
    for (auto& p : plan_) {
      if (p.dest == Dest::number && !in_place_) reserve_populated(*p.target, estimate);
    }
    if (opt_.load_mode) log_.mode.reserve(has_dest(Dest::mode) ? estimate : 0);
    if (opt_.load_seq) log_.seq.reserve(has_dest(Dest::seq) ? estimate : 0);
  }

  bool has_dest(Dest d) const noexcept {
    return std::any_of(plan_.begin(), plan_.end(), [d](const ColumnPlan& p) { return p.dest == d; });
  }

  static std::size_t count_fields(std::string_view line) noexcept {
    return static_cast<std::size_t>(std::count(line.begin(), line.end(), ',')) + 1;
  }

  // Parses one data row into row_values_/row_mode_/row_seq_. Returns an issue or nothing.
  std::optional<RowIssue> parse_row(std::string_view line) {
    if (fast_row(line)) return std::nullopt;
    return parse_row_general(line);
  }

  // The common case in one pass: every field exactly a number (no blanks, no '+') or, for
  // the text and skipped columns, anything without a comma, and the right field count. It
  // accepts a subset of what parse_row_general accepts, with the same values (the same
  // std::from_chars on the same characters: a number never extends over a comma); anything
  // else (blanks, '+', a bad or missing field) goes to parse_row_general, which decides.
  bool fast_row(std::string_view line) noexcept {
    const std::size_t ncols = plan_.size();
    const char* p = line.data();
    const char* const end = p + line.size();
    for (std::size_t c = 0; c < ncols; ++c) {
      const ColumnPlan& plan = plan_[c];
      const bool last = c + 1 == ncols;
      const char* q = p;
      if (plan.dest == Dest::number) {
        if (p == end || *p == '+') return false;
        double x = 0.0;
        q = parse_simple_double(p, end, &x);
        if (!q) {
          const auto r = std::from_chars(p, end, x);
          if (r.ec != std::errc() || !std::isfinite(x)) return false;
          q = r.ptr;
        }
        row_values_[plan.slot] = x;
      } else if (plan.dest == Dest::seq) {
        std::int64_t v = 0;
        const auto r = std::from_chars(p, end, v);
        if (r.ec != std::errc()) return false;
        q = r.ptr;
        row_seq_ = v;
      } else {
        while (q != end && *q != ',') ++q;
        if (plan.dest == Dest::mode) row_mode_ = trim(std::string_view(p, static_cast<std::size_t>(q - p)));
      }
      if (last) return q == end;
      if (q == end || *q != ',') return false;
      p = q + 1;
    }
    return true;
  }

  std::optional<RowIssue> parse_row_general(std::string_view line) {
    const std::size_t ncols = plan_.size();
    const char* p = line.data();
    const char* const end = line.data() + line.size();
    std::optional<RowIssue> issue;
    for (std::size_t c = 0; c < ncols; ++c) {
      const char* comma = static_cast<const char*>(
          std::memchr(p, ',', static_cast<std::size_t>(end - p)));
      const bool last = c + 1 == ncols;
      if (!comma && !last) return field_count_issue(line);
      const char* fend = last ? end : comma;
      if (last && comma) return field_count_issue(line);
      const ColumnPlan& plan = plan_[c];
      if (plan.dest != Dest::skip) {
        std::string_view f = trim(std::string_view(p, static_cast<std::size_t>(fend - p)));
        if (plan.dest == Dest::number) {
          if (f.empty()) return field_issue(line, c, "empty field");
          const char* b = f.data();
          if (*b == '+' && f.size() > 1 && f[1] != '-' && f[1] != '+') ++b;
          double x = 0.0;
          auto [ptr, ec] = std::from_chars(b, f.data() + f.size(), x);
          if (ec == std::errc::result_out_of_range) {
            return field_issue(line, c, "number out of range '" + excerpt(f) + "'");
          }
          if (ec != std::errc() || ptr != f.data() + f.size()) {
            return field_issue(line, c, "not a number '" + excerpt(f) + "'");
          }
          if (!std::isfinite(x)) {
            return field_issue(line, c, "non-finite value '" + excerpt(f) + "'");
          }
          row_values_[plan.slot] = x;
        } else if (plan.dest == Dest::seq) {
          std::int64_t s = 0;
          auto [ptr, ec] = std::from_chars(f.data(), f.data() + f.size(), s);
          if (f.empty() || ec != std::errc() || ptr != f.data() + f.size()) {
            return field_issue(line, c, "not an integer '" + excerpt(f) + "'");
          }
          row_seq_ = s;
        } else {
          row_mode_ = f;
        }
      }
      p = fend + 1;
    }
    return issue;
  }

  std::optional<RowIssue> field_count_issue(std::string_view line) const {
    const std::size_t ncols = plan_.size();
    const std::size_t have = count_fields(line);
    if (have < ncols) {
      return RowIssue{have, "malformed row: " + std::to_string(have) + " fields, the header has " +
                                std::to_string(ncols)};
    }
    return RowIssue{ncols, "malformed row: " + std::to_string(have) + " fields, the header has " +
                               std::to_string(ncols)};
  }

  // A bad field; a wrong field count takes precedence (it usually explains the bad field).
  std::optional<RowIssue> field_issue(std::string_view line, std::size_t c, std::string msg) const {
    if (count_fields(line) != plan_.size()) return field_count_issue(line);
    return RowIssue{c, std::move(msg)};
  }

  // Rows go to the columns through a small column-major stage (kStage rows, cache-resident),
  // appended a block at a time: one sequential copy per column instead of one store per
  // column and row scattered over as many output streams.
  void commit_row() {
    for (std::size_t k = 0; k < numbers_.size(); ++k) stage_[k * kStage + staged_] = row_values_[numbers_[k].second];
    if (++staged_ == kStage) flush_stage();
    if (opt_.load_mode && mode_present_) {
      std::size_t id = 0;
      while (id < log_.mode_names.size() && log_.mode_names[id] != row_mode_) ++id;
      if (id == log_.mode_names.size()) log_.mode_names.emplace_back(row_mode_);
      log_.mode.push_back(static_cast<std::uint16_t>(id));
    }
    if (opt_.load_seq && seq_present_) log_.seq.push_back(row_seq_);
    ++log_.rows;
  }

  void handle_issue(const RowIssue& issue) {
    const std::size_t col = issue.column;
    const std::string name = col < plan_.size() ? plan_[col].name : std::string();
    if (!opt_.skip_bad_rows) fail(line_no_, col + 1, name, issue.message);
    ++log_.skipped_rows;
    if (log_.skip_reasons.size() < opt_.max_skip_reasons) {
      log_.skip_reasons.push_back(
          format_what(file_, line_no_, col + 1, name, issue.message));
    }
  }

  void read_rows() {
    mode_present_ = has_dest(Dest::mode);
    seq_present_ = has_dest(Dest::seq);
    numbers_.clear();
    for (const auto& p : plan_)
      if (p.dest == Dest::number) numbers_.emplace_back(p.target, p.slot);
    stage_.assign(numbers_.size() * kStage, 0.0);
    staged_ = 0;
    std::string_view line;
    bool reserved = false;
    bool have_t = false;
    double last_t = 0.0;
    while (next_line(line)) {
      if (line.empty()) continue;
      if (line[0] == '#') {
        comment(line);
        continue;
      }
      if (blank(line)) continue;
      if (!reserved) {
        reserve_for(line.size());
        reserved = true;
      }
      if (auto issue = parse_row(line)) {
        handle_issue(*issue);
        continue;
      }
      const double t = row_values_[plan_[t_column_].slot];
      if (have_t && t < last_t) {
        char buf[96];
        std::snprintf(buf, sizeof buf, "time goes backwards: t_s = %.9g after %.9g", t, last_t);
        handle_issue(RowIssue{t_column_, buf});
        continue;
      }
      if (mode_present_ && opt_.load_mode && log_.mode_names.size() == 65535 &&
          std::find(log_.mode_names.begin(), log_.mode_names.end(), row_mode_) ==
              log_.mode_names.end()) {
        if (in_parts_) throw Reread{};  // where the 65536th is depends on earlier parts
        handle_issue(RowIssue{mode_column(), "too many distinct mode values (65535)"});
        continue;
      }
      if (!have_t) {
        first_row_line_ = line_no_;
        first_t_ = t;
        have_first_row_ = true;
      }
      have_t = true;
      last_t = t;
      commit_row();
    }
    flush_stage();
  }

  void flush_stage() {
    if (in_place_) {
      if (staged_ > place_end_ - place_next_) throw Reread{};  // more rows than counted
      for (std::size_t k = 0; k < numbers_.size(); ++k)
        std::memcpy(numbers_[k].first->data() + place_next_, stage_.data() + k * kStage, staged_ * sizeof(double));
      place_next_ += staged_;
    } else {
      for (std::size_t k = 0; k < numbers_.size(); ++k) {
        const double* b = stage_.data() + k * kStage;
        numbers_[k].first->insert(numbers_[k].first->end(), b, b + staged_);
      }
    }
    staged_ = 0;
  }

  void finish() {
    if (log_.rows == 0) {
      if (log_.skipped_rows > 0) {
        fail(line_no_ + 1, 1, "",
             "no valid data rows (" + std::to_string(log_.skipped_rows) +
                 " skipped; first: " + log_.skip_reasons.front() + ")");
      }
      fail(line_no_ + 1, 1, "", "no data rows after the header (line " +
                                   std::to_string(header_line_) + ")");
    }
  }

  std::size_t mode_column() const noexcept {
    for (std::size_t c = 0; c < plan_.size(); ++c) {
      if (plan_[c].dest == Dest::mode) return c;
    }
    return 0;
  }

  LineReader in_;
  const std::string& file_;
  const ReadOptions& opt_;
  bool in_parts_ = false;  // one of several parts: the mode limit is checked at the join
  bool in_place_ = false;  // numbers written into columns sized already, rows [next, end)
  std::size_t place_next_ = 0;
  std::size_t place_end_ = 0;
  Log log_;
  std::size_t line_no_ = 0;
  std::size_t header_line_ = 0;
  std::size_t first_row_line_ = 0;  // line and time stamp of the first row kept
  double first_t_ = 0.0;
  bool have_first_row_ = false;
  std::size_t reserve_bytes_ = 0;   // bytes the columns are reserved for (0: what is left)
  std::vector<ColumnPlan> plan_;
  std::vector<std::pair<std::vector<double>*, std::size_t>> numbers_;  // number columns: target, slot
  static constexpr std::size_t kStage = 256;
  std::vector<double> stage_;  // [number column k][row in the stage]
  std::size_t staged_ = 0;
  std::size_t t_column_ = 0;
  std::vector<double> row_values_;
  std::string_view row_mode_;
  std::int64_t row_seq_ = 0;
  bool mode_present_ = false;
  bool seq_present_ = false;
};

// RAII file descriptor.
struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

// Below this many data bytes per part, parsing in parts does not pay for the threads.
constexpr std::uint64_t kMinPartBytes = std::uint64_t{4} << 20;

}  // namespace

Log parse_log_v1(std::string_view text, const std::string& file, const ReadOptions& options) {
  return Parser(LineReader(text), file, options).run();
}

Log read_log_v1(const std::string& path, const ReadOptions& options) {
  Fd f;
  // O_NONBLOCK: a FIFO without a writer opens at once (and is refused below) instead of
  // blocking in open(2) until one appears; pread on a regular file ignores the flag.
  f.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK | O_NOCTTY);
  if (f.fd < 0) throw_io(path, "cannot open", errno);
  struct stat st {};
  if (::fstat(f.fd, &st) != 0) throw_io(path, "cannot stat", errno);
  if (!S_ISREG(st.st_mode))
    throw LogError(path, 0, 0, "",
                   std::string("not a regular file (") +
                       (S_ISDIR(st.st_mode)    ? "a directory"
                        : S_ISFIFO(st.st_mode) ? "a FIFO"
                        : S_ISSOCK(st.st_mode) ? "a socket"
                                               : "a device") +
                       "): a log is a file written by forcefreed's recorder or a tool");
  const auto size = static_cast<std::uint64_t>(st.st_size);
  const std::size_t piece = options.release_chunk_bytes > 0 ? options.release_chunk_bytes : std::size_t{1} << 20;
  std::size_t parts = options.threads > 0 ? options.threads : std::max(1u, std::thread::hardware_concurrency());
  // The one-pass semantics of skip_bad_rows (a skipped row does not move "the previous time
  // stamp") need the rows in order: one part.
  if (options.skip_bad_rows) parts = 1;
  parts = static_cast<std::size_t>(std::min<std::uint64_t>(parts, std::max<std::uint64_t>(1, size / kMinPartBytes)));
  if (parts > 1) {
    try {
      return Parser(LineReader(f.fd, path, 0, size, size, piece), path, options).run_parts(f.fd, size, piece, parts);
    } catch (const Parser::Reread&) {
      // fall through: one pass decides (the row naming the 65536th mode; a file that changed)
    }
  }
  return Parser(LineReader(f.fd, path, 0, size, size, piece), path, options).run();
}

// ---------------------------------------------------------------------------------------
// Writer

LogWriter::LogWriter(std::FILE* out, const LogColumns& columns,
                     const std::map<std::string, std::string>& meta)
    : out_(out), columns_(columns) {
  if (!out_) throw std::invalid_argument("LogWriter: null FILE*");
  if (columns_.joints < 1) throw std::invalid_argument("LogWriter: joints must be >= 1");
  std::string head = "# forcefree log v1\n";
  for (const auto& [k, v] : meta) {
    if (k.empty() || k.find_first_of(" \t:\r\n") != std::string::npos ||
        v.find_first_of("\r\n") != std::string::npos) {
      throw std::invalid_argument("LogWriter: bad metadata key or value '" + k + "'");
    }
    head += "# " + k + ": " + v + "\n";
  }
  head += header() + "\n";
  if (std::fwrite(head.data(), 1, head.size(), out_) != head.size()) {
    throw std::runtime_error("LogWriter: write error");
  }
  line_.reserve(4096);
}

std::string LogWriter::header() const {
  std::string h = "t_s";
  const int n = columns_.joints;
  auto group = [&](Group g) {
    for (int j = 1; j <= n; ++j) h += ',' + group_column(g, j);
  };
  group(Group::q);
  group(Group::dq);
  group(columns_.effort_kind == EffortKind::current_A ? Group::current : Group::torque);
  if (columns_.ddq) group(Group::ddq);
  if (columns_.temp) group(Group::temp);
  if (columns_.tau_cmd) group(Group::tau_cmd);
  if (columns_.tau_ext) group(Group::tau_ext);
  if (columns_.tau_ext_est) group(Group::tau_ext_est);
  if (columns_.tau_ext_band) group(Group::tau_ext_band);
  if (columns_.wrench_est)
    for (std::string_view w : kWrenchColumns) (h += ',') += w;
  if (columns_.mode) h += ",mode";
  if (columns_.seq) h += ",seq";
  return h;
}

namespace {

void append_number(std::string& line, double x) {
  if (!std::isfinite(x)) throw std::invalid_argument("LogWriter: non-finite value");
  char buf[32];
  auto [p, ec] = std::to_chars(buf, buf + sizeof buf, x, std::chars_format::general, 9);
  if (ec != std::errc()) throw std::runtime_error("LogWriter: number formatting failed");
  line.append(buf, p);
}

void append_group(std::string& line, std::span<const double> v, std::size_t n, const char* what) {
  if (v.size() != n) {
    throw std::invalid_argument(std::string("LogWriter: ") + what + " has " +
                                std::to_string(v.size()) + " values, expected " +
                                std::to_string(n));
  }
  for (double x : v) {
    line += ',';
    append_number(line, x);
  }
}

}  // namespace

void LogWriter::write(const LogRow& row) {
  const auto n = static_cast<std::size_t>(columns_.joints);
  line_.clear();
  append_number(line_, row.t_s);
  append_group(line_, row.q_rad, n, "q_rad");
  append_group(line_, row.dq_rad_s, n, "dq_rad_s");
  append_group(line_, row.effort, n, "effort");
  if (columns_.ddq) append_group(line_, row.ddq_rad_s2, n, "ddq_rad_s2");
  if (columns_.temp) append_group(line_, row.temp_C, n, "temp_C");
  if (columns_.tau_cmd) append_group(line_, row.tau_cmd_Nm, n, "tau_cmd_Nm");
  if (columns_.tau_ext) append_group(line_, row.tau_ext_Nm, n, "tau_ext_Nm");
  if (columns_.tau_ext_est) append_group(line_, row.tau_ext_est_Nm, n, "tau_ext_est_Nm");
  if (columns_.tau_ext_band) append_group(line_, row.tau_ext_band_Nm, n, "tau_ext_band_Nm");
  if (columns_.wrench_est) append_group(line_, row.wrench_est, std::size(kWrenchColumns), "wrench_est");
  if (columns_.mode) {
    if (row.mode.find_first_of(",\r\n") != std::string_view::npos || trim(row.mode).empty() ||
        row.mode[0] == '#') {
      throw std::invalid_argument("LogWriter: mode must be non-empty without ',', CR, LF");
    }
    line_ += ',';
    line_ += row.mode;
  }
  if (columns_.seq) {
    char buf[24];
    auto [p, ec] = std::to_chars(buf, buf + sizeof buf, row.seq);
    (void)ec;
    line_ += ',';
    line_.append(buf, p);
  }
  line_ += '\n';
  if (std::fwrite(line_.data(), 1, line_.size(), out_) != line_.size()) {
    throw std::runtime_error("LogWriter: write error");
  }
  ++rows_;
}

}  // namespace ff::log
