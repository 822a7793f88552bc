#pragma once
// `uniwm model average`: model folders of one architecture and one vocabulary, averaged tensor
// by tensor (a "model soup" / SWA over checkpoints of one run or of runs branched from one
// checkpoint), written as a model folder that loads as any other. Averaging only makes sense
// where every folder gives each token id the same meaning, so the files that define the ids
// must be byte-identical; everything is checked before anything is written.
#include <filesystem>
#include <vector>

namespace uniwm::worldmodel {

// weights: one per input (any positive finite values, normalised to sum 1), or empty for the
// plain mean. Tensors keep the first input's stored dtype; the sum is taken in double. The
// inference files of the first input (tokenizers, vocabulary, uniwm.json) are copied, the
// training state (optimizer, pixel map, trainer state, log) is not, and averaged_from.json
// records the inputs, their weights and the steps their trainer_state.json gives.
void average_folders(const std::vector<std::filesystem::path>& inputs, const std::filesystem::path& out,
                     std::vector<double> weights = {});

}  // namespace uniwm::worldmodel
