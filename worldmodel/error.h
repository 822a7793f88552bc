#pragma once
// The project's one exception type: a message that names the file, tensor or field at fault.
#include <stdexcept>
#include <string>

namespace uniwm {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Thrown for invalid user input that a CLI reports as a usage error (exit code 2).
class UsageError : public Error {
 public:
  using Error::Error;
};

}  // namespace uniwm
