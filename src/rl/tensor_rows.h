#pragma once
// Rows of float tensors from observations and flat buffers (the trainer's batches).

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "rl/lander_env.h"

namespace titanrl {

/// A rows x cols float tensor holding a copy of v (row-major).
inline torch::Tensor RowTensor(const std::vector<float>& v, std::int64_t rows, std::int64_t cols) {
  return torch::from_blob(const_cast<float*>(v.data()), {rows, cols}, torch::kFloat32).clone();
}

/// One observation as a 1 x size row.
inline torch::Tensor ObservationRow(const Observation& o) {
  const std::vector<float> row(o.begin(), o.end());
  return RowTensor(row, 1, o.size);
}

}  // namespace titanrl
