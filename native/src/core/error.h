// One error type for everything a user can get wrong: a file, a value, a line.
// Internal invariants use SUNSHIFT_CHECK instead, which reports a bug, not a user mistake.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace sunshift {

// A user-facing error. Derives from std::invalid_argument so pybind11 maps it to ValueError.
// The message always says what is wrong and where: "<file>:<line>: <problem>" or "<file>: <problem>".
class Error : public std::invalid_argument {
 public:
  explicit Error(const std::string& message) : std::invalid_argument(message) {}
};

// Thrown when a progress callback asked to stop. Not an error of the input.
class Cancelled : public std::runtime_error {
 public:
  Cancelled() : std::runtime_error("cancelled") {}
};

// Builds a message from streamable parts: throw Error(Format(path, ": expected ", n, " vertices")).
template <typename... Args>
std::string Format(const Args&... args) {
  std::ostringstream out;
  (out << ... << args);
  return out.str();
}

// A failed internal invariant: a bug in Sunshift, never the user's input. Thrown (not aborted) so
// that a bug inside Blender becomes a Python exception instead of killing the artist's session.
class InternalError : public std::logic_error {
 public:
  explicit InternalError(const std::string& message) : std::logic_error(message) {}
};

}  // namespace sunshift

#define SUNSHIFT_CHECK(cond)                                                                   \
  do {                                                                                         \
    if (!(cond))                                                                               \
      throw ::sunshift::InternalError(::sunshift::Format(__FILE__, ":", __LINE__,              \
                                                         ": internal check failed: " #cond)); \
  } while (0)
