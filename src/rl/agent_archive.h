#pragma once
// An agent's learned state in a libtorch archive: the networks, their targets (and the averaged
// actor) and the optimizers' moments. Checkpoints hold one; the trainer also keeps copies as
// bytes (the best checkpoint's agent, the state an attempt starts from).

#include <torch/torch.h>

#include <string>

#include "rl/ddpg.h"

namespace titanrl {

/// Writes a module's parameters and buffers under `prefix`.
void WriteModule(torch::serialize::OutputArchive& a, const std::string& prefix,
                 const torch::nn::Module& m);
/// Reads them back; InputError on a wrong shape or non-finite values.
void ReadModule(torch::serialize::InputArchive& a, const std::string& prefix, torch::nn::Module& m);

void WriteAgent(torch::serialize::OutputArchive& a, const DdpgAgent& agent);
void ReadAgent(torch::serialize::InputArchive& a, DdpgAgent& agent);

/// The archive as bytes, and bytes as an archive (a std::exception on bytes that are not one).
std::string ArchiveBytes(torch::serialize::OutputArchive& a);
torch::serialize::InputArchive ArchiveOf(const std::string& bytes);

/// Bytes as a 1-D uint8 tensor (to store them in an archive), and back (InputError naming
/// `key` unless the tensor is one).
torch::Tensor BytesTensor(const std::string& bytes);
std::string TensorBytes(const torch::Tensor& t, const std::string& key);

}  // namespace titanrl
