// The median of a sample, numpy's convention: the mean of the two middle values for an even count.
#pragma once

#include <algorithm>
#include <vector>

#include "core/error.h"

namespace sunshift {

// Median of *v, which it reorders (nth_element); v must not be empty.
inline float Median(std::vector<float>* v) {
  SUNSHIFT_CHECK(!v->empty());
  const size_t mid = v->size() / 2;
  std::nth_element(v->begin(), v->begin() + mid, v->end());
  const float upper = (*v)[mid];
  if (v->size() % 2 == 1) return upper;
  return 0.5f * (upper + *std::max_element(v->begin(), v->begin() + mid));
}

}  // namespace sunshift
