// The model lab's error reporting: library functions return Result<T> (a value or a LabError);
// only the CLI (tools/ffmodel/cli.hpp unwrap()) maps an error's kind to an exit code.
// Inside the library a failure is raised with invalid_input()/runtime_failure() and turned into
// a Result at the public function's boundary by guarded(). Not RT.
#pragma once

#include <stdexcept>
#include <string>
#include <utility>
#include <variant>

namespace ff::ffmodel {

struct LabError {
  enum class Kind {
    invalid_input,  // the log, the config or an argument is wrong (the user can fix it)
    runtime,        // the computation failed (a fit did not converge, a file could not be written)
  };
  Kind kind = Kind::invalid_input;
  std::string message;  // "FILE:LINE:COL: ..." when a place in a file is known
};

// Internal carrier of a LabError through the library's call stack (never crosses the API).
class LabFailure : public std::runtime_error {
 public:
  explicit LabFailure(LabError e) : std::runtime_error(e.message), error_(std::move(e)) {}
  const LabError& error() const noexcept { return error_; }

 private:
  LabError error_;
};

[[noreturn]] inline void invalid_input(std::string message) {
  throw LabFailure(LabError{LabError::Kind::invalid_input, std::move(message)});
}
[[noreturn]] inline void runtime_failure(std::string message) {
  throw LabFailure(LabError{LabError::Kind::runtime, std::move(message)});
}

template <class T>
class Result {
 public:
  Result(T value) : v_(std::move(value)) {}  // NOLINT: implicit by design
  Result(LabError error) : v_(std::move(error)) {}  // NOLINT
  bool ok() const noexcept { return v_.index() == 0; }
  explicit operator bool() const noexcept { return ok(); }
  // The value; an error re-raised as LabFailure (tests: the message shows in the failure).
  const T& value() const& {
    if (!ok()) throw LabFailure(error());
    return std::get<0>(v_);
  }
  T& value() & {
    if (!ok()) throw LabFailure(error());
    return std::get<0>(v_);
  }
  T&& value() && {
    if (!ok()) throw LabFailure(error());
    return std::get<0>(std::move(v_));
  }
  const LabError& error() const { return std::get<1>(v_); }

 private:
  std::variant<T, LabError> v_;
};

// Runs f() and returns its value, or the LabError it raised.
template <class F>
auto guarded(F&& f) -> Result<decltype(f())> {
  try {
    return f();
  } catch (const LabFailure& e) {
    return e.error();
  }
}

}  // namespace ff::ffmodel
