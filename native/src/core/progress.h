// Progress reporting and cooperative cancellation for long stages.
#pragma once

#include <functional>
#include <string>

#include "core/error.h"

namespace sunshift {

// Called with the stage name and the fraction done in [0, 1]. Returning false asks the work to stop:
// the callee then throws Cancelled at its next check. May be called from any one thread at a time.
using ProgressCallback = std::function<bool(const std::string& stage, double fraction)>;

class Progress {
 public:
  Progress() = default;
  explicit Progress(ProgressCallback callback) : callback_(std::move(callback)) {}

  // Reports progress; throws Cancelled if the callback asked to stop.
  void Report(const std::string& stage, double fraction) const {
    if (callback_ && !callback_(stage, fraction)) throw Cancelled();
  }

 private:
  ProgressCallback callback_;
};

}  // namespace sunshift
