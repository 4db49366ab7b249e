#include "log/log_v1.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <optional>
#include <set>
#include <system_error>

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
  t, q, dq, ddq, current, torque, temp, tau_cmd, tau_ext, mode, seq, unknown
};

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
};

std::string group_column(Group g, int joint) {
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
  for (const auto& p : kPatterns) {
    if (name.size() <= p.prefix.size() + p.suffix.size()) continue;
    if (name.substr(0, p.prefix.size()) != p.prefix) continue;
    if (name.substr(name.size() - p.suffix.size()) != p.suffix) continue;
    const std::string_view digits =
        name.substr(p.prefix.size(), name.size() - p.prefix.size() - p.suffix.size());
    if (digits.empty() || digits.size() > 3 || digits[0] == '0') continue;
    int j = 0;
    auto [ptr, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), j);
    if (ec != std::errc() || ptr != digits.data() + digits.size()) continue;
    return {p.group, j};
  }
  return {};
}

enum class Dest : std::uint8_t { skip, number, mode, seq };

struct ColumnPlan {
  std::string name;
  Dest dest = Dest::skip;
  std::vector<double>* target = nullptr;  // Dest::number
  std::size_t slot = 0;                   // index into the row buffer
};

// A row-level problem: column index (0-based) and message.
struct RowIssue {
  std::size_t column;  // 0-based field index, or ncols for "extra fields"
  std::string message;
};

class Parser {
 public:
  Parser(std::string_view text, const std::string& file, const ReadOptions& opt)
      : text_(text), file_(file), opt_(opt) {
    log_.file = file;
    if (text_.substr(0, 3) == "\xEF\xBB\xBF") pos_ = 3;  // UTF-8 byte order mark
  }

  // For a page-aligned mmap'ed text: drop the pages already parsed (MADV_DONTNEED), so the
  // peak resident memory is the parsed columns plus one chunk of the file.
  void release_parsed_pages(bool on) noexcept { release_ = on; }

  Log run() {
    read_preamble_and_header();
    read_rows();
    return std::move(log_);
  }

 private:
  // Next line [begin, end) without the newline (and without a trailing '\r').
  bool next_line(std::string_view& line) {
    if (pos_ >= text_.size()) return false;
    const char* base = text_.data() + pos_;
    const std::size_t left = text_.size() - pos_;
    const void* nl = std::memchr(base, '\n', left);
    std::size_t len = nl ? static_cast<std::size_t>(static_cast<const char*>(nl) - base) : left;
    pos_ += len + (nl ? 1 : 0);
    if (len > 0 && base[len - 1] == '\r') --len;
    line = std::string_view(base, len);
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
           text_.empty() ? "empty file: expected a header line (t_s,q1_rad,...)"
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
      if (cls[c].joint > n) {
        fail(header_line_, c + 1, names[c],
             "column refers to joint " + std::to_string(cls[c].joint) + " but the log has joints 1.." +
                 std::to_string(n) + " (q1_rad..q" + std::to_string(n) + "_rad)");
      }
    }
    for (Group g : {Group::ddq, Group::temp, Group::tau_cmd, Group::tau_ext}) {
      int present = 0;
      for (const auto& k : cls) present += k.group == g ? 1 : 0;
      if (present == 0 || present == n) continue;
      for (int j = 1; j <= n; ++j) {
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
        default: return nullptr;
      }
    };
    for (std::size_t c = 0; c < ncols; ++c) {
      auto* v = group_vec(cls[c].group);
      if (v && want(cls[c].group) && v->empty()) v->resize(nj);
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
    const std::size_t left = text_.size() - pos_ + first_row_bytes;
    const std::size_t estimate = left / std::max<std::size_t>(first_row_bytes + 1, 1) * 21 / 20 + 16;
    for (auto& p : plan_) {
      if (p.dest == Dest::number) p.target->reserve(estimate);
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

  void commit_row() {
    for (const auto& p : plan_) {
      if (p.dest == Dest::number) p.target->push_back(row_values_[p.slot]);
    }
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
      if (release_) release_before(line.data());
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
        handle_issue(RowIssue{mode_column(), "too many distinct mode values (65535)"});
        continue;
      }
      have_t = true;
      last_t = t;
      commit_row();
    }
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

  void release_before(const char* line_start) noexcept {
    const auto at = static_cast<std::size_t>(line_start - text_.data());
    if (at - released_ < opt_.release_chunk_bytes) return;
    const auto page = static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
    const std::size_t upto = at / page * page;
    if (upto <= released_) return;
    // Only pages strictly before the current line: nothing parsed later points into them
    // (metadata and mode names are copied).
    ::madvise(const_cast<char*>(text_.data()) + released_, upto - released_, MADV_DONTNEED);
    released_ = upto;
  }

  std::size_t mode_column() const noexcept {
    for (std::size_t c = 0; c < plan_.size(); ++c) {
      if (plan_[c].dest == Dest::mode) return c;
    }
    return 0;
  }

  std::string_view text_;
  const std::string& file_;
  const ReadOptions& opt_;
  Log log_;
  std::size_t pos_ = 0;
  std::size_t line_no_ = 0;
  std::size_t header_line_ = 0;
  std::vector<ColumnPlan> plan_;
  std::size_t t_column_ = 0;
  std::vector<double> row_values_;
  std::string_view row_mode_;
  std::int64_t row_seq_ = 0;
  bool mode_present_ = false;
  bool seq_present_ = false;
  bool release_ = false;
  std::size_t released_ = 0;
};

// RAII read-only mapping of a whole file.
class MappedFile {
 public:
  explicit MappedFile(const std::string& path) {
    fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd_ < 0) throw LogError(path, 0, 0, "", std::string("cannot open: ") + std::strerror(errno));
    struct stat st {};
    if (::fstat(fd_, &st) != 0) {
      const int e = errno;
      ::close(fd_);
      throw LogError(path, 0, 0, "", std::string("cannot stat: ") + std::strerror(e));
    }
    if (!S_ISREG(st.st_mode)) {
      ::close(fd_);
      throw LogError(path, 0, 0, "", "not a regular file");
    }
    size_ = static_cast<std::size_t>(st.st_size);
    if (size_ > 0) {
      void* m = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd_, 0);
      if (m == MAP_FAILED) {
        const int e = errno;
        ::close(fd_);
        throw LogError(path, 0, 0, "", std::string("cannot mmap: ") + std::strerror(e));
      }
      data_ = m;
      ::madvise(data_, size_, MADV_SEQUENTIAL);
    }
  }
  ~MappedFile() {
    if (data_) ::munmap(data_, size_);
    if (fd_ >= 0) ::close(fd_);
  }
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  std::string_view text() const noexcept {
    return data_ ? std::string_view(static_cast<const char*>(data_), size_) : std::string_view();
  }

 private:
  int fd_ = -1;
  void* data_ = nullptr;
  std::size_t size_ = 0;
};

}  // namespace

Log parse_log_v1(std::string_view text, const std::string& file, const ReadOptions& options) {
  return Parser(text, file, options).run();
}

Log read_log_v1(const std::string& path, const ReadOptions& options) {
  MappedFile f(path);
  Parser parser(f.text(), path, options);
  parser.release_parsed_pages(!f.text().empty() && options.release_chunk_bytes > 0);
  return parser.run();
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
