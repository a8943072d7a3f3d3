#pragma once
// Progress reporting and cancellation shared by the atlas stages. A stage reports fractions of
// its own work in [0, 1]; a ProgressRange maps them into the caller's [begin, end] share.

#include <functional>
#include <string>

#include "core/common/status.h"

namespace flexi {

/// Called with the fraction of the work done, in [0, 1], non-decreasing. Returning false cancels:
/// the running function stops at its next check and returns atlasCancelled().
using AtlasProgress = std::function<bool(float)>;

/// The Status of a cancelled atlas computation (kFailedPrecondition: the status codes have no
/// dedicated "cancelled" code).
inline Status atlasCancelled() { return failedPrecondition("atlas computation cancelled by the progress callback"); }

/// A sub-range [begin, end] of a parent callback (which may be empty: then nothing is reported).
class ProgressRange {
 public:
  ProgressRange(const AtlasProgress* parent, float begin, float end) : parent_(parent), begin_(begin), end_(end) {}
  /// Reports `fraction` of this range; false when the callback asked to cancel.
  bool report(float fraction) const {
    if (parent_ == nullptr || !*parent_) return true;
    const float f = fraction < 0.0f ? 0.0f : (fraction > 1.0f ? 1.0f : fraction);
    return (*parent_)(begin_ + (end_ - begin_) * f);
  }
  /// The part [a, b] of this range as a range of its own.
  ProgressRange sub(float a, float b) const {
    return {parent_, begin_ + (end_ - begin_) * a, begin_ + (end_ - begin_) * b};
  }
  Status check(float fraction) const { return report(fraction) ? Status::ok() : atlasCancelled(); }

 private:
  const AtlasProgress* parent_;
  float begin_, end_;
};

}  // namespace flexi
