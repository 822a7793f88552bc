// uniwm model init: a model folder (this project's, or a Hugging Face Anole folder) with
// deterministic random weights.
// uniwm forward: logits of a token sequence, full pass or token by token through the KV cache.
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>

#include "cli/commands.h"
#include "cli/io_util.h"
#include "worldmodel/anole_layout.h"
#include "worldmodel/average_folder.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/peft_adapter.h"
#include "worldmodel/quantize_folder.h"
#include "worldmodel/transformer.h"

namespace uniwm::cli {

void add_model_commands(CLI::App& app, Action& run) {
  auto* group = app.add_subcommand("model", "Model folders: init, quantize, average");
  group->require_subcommand(1);
  {
    auto* cmd = group->add_subcommand("init", "Write a model folder with random weights: this project's layout, or a Hugging Face Anole folder");
    struct Opts {
      std::string config, out, dtype, layout = "uniwm";
      int image_size = 512;
      std::uint64_t seed = 0;
      float std = 0.02f, norm_jitter = 0.0f;
      double shard_mb = 0;
      bool bin_tokens = false, opens_images = false;
    };
    auto o = std::make_shared<Opts>();
    cmd->add_option("--config", o->config, "Hugging Face style config.json")->required()->check(CLI::ExistingFile);
    cmd->add_option("--out", o->out, "output folder")->required();
    cmd->add_option("--seed", o->seed, "random seed")->capture_default_str();
    cmd->add_option("--init-std", o->std, "standard deviation of the weight matrices")->capture_default_str();
    cmd->add_option("--norm-jitter", o->norm_jitter, "random spread of norm weights and biases (0: ones, zeros)")->capture_default_str();
    cmd->add_option("--dtype", o->dtype, "stored dtype: F32, F16 or BF16 (default: F32 for the uniwm layout, BF16 for anole)");
    cmd->add_option("--layout", o->layout,
                    "uniwm (config.json + model.safetensors) or anole (Hugging Face Chameleon/Anole folder: shards, index, "
                    "vocabulary_map, tokenizer.json, VQGAN weights)")
        ->check(CLI::IsMember({"uniwm", "anole"}))
        ->capture_default_str();
    cmd->add_option("--image-size", o->image_size, "anole layout: the image processor's size")->capture_default_str();
    cmd->add_flag("--bin-tokens", o->bin_tokens,
                  "anole layout: an official UniWM model's folder (the 1554 bin tokens added after the vocabulary, the "
                  "embedding resized), which `uniwm navigate --model` runs");
    cmd->add_flag("--opens-images", o->opens_images,
                  "anole layout: the random model opens an image at once in its visualisation substep, as a trained UniWM "
                  "does (a plain random one writes no <racm3:break>, so the official generation finds no view)");
    cmd->add_option("--shard-mb", o->shard_mb, "write shards of about this many MB with model.safetensors.index.json (0: one file)")
        ->check(CLI::NonNegativeNumber);
    cmd->callback([&run, o] {
      run = [o] {
        const bool anole = o->layout == "anole";
        const auto dtype = worldmodel::parse_dtype(o->dtype.empty() ? (anole ? "BF16" : "F32") : o->dtype);
        if (!dtype || !worldmodel::is_floating(*dtype)) throw UsageError("--dtype must be F32, F16 or BF16");
        if (!anole && (o->bin_tokens || o->opens_images)) throw UsageError("--bin-tokens and --opens-images need --layout anole");
        if (anole) {
          worldmodel::AnoleLayoutOptions options;
          options.dtype = *dtype;
          options.seed = o->seed;
          options.image_size = o->image_size;
          options.bin_tokens = o->bin_tokens;
          options.opens_images = o->opens_images;
          if (o->shard_mb > 0) options.shard_bytes = static_cast<std::size_t>(o->shard_mb * 1e6);
          worldmodel::write_anole_folder(o->out, worldmodel::read_json_file(o->config, "config"), options);
          return;
        }
        worldmodel::Model::random(worldmodel::ModelConfig::load(o->config), o->seed, o->std, o->norm_jitter).save(o->out, *dtype, static_cast<std::size_t>(o->shard_mb * 1e6));
      };
    });
  }
  {
    auto* cmd = group->add_subcommand("quantize",
                                       "Write a model folder again with BF16 weights, or int8 weight-only (linear layers, embedding, lm_head: "
                                       "I8 with an F32 scale per row); it loads as it is, without quantising again");
    struct Opts {
      std::string in, out, dtype;
      double shard_mb = 0;
    };
    auto o = std::make_shared<Opts>();
    cmd->add_option("--in", o->in, "model folder: this project's or a Hugging Face Anole folder")->required()->check(CLI::ExistingDirectory);
    cmd->add_option("--out", o->out, "output folder")->required();
    cmd->add_option("--dtype", o->dtype, "int8 or bf16")->required()->check(CLI::IsMember({"int8", "bf16"}));
    cmd->add_option("--shard-mb", o->shard_mb, "shards of about this many MB (0: as the input)")->check(CLI::NonNegativeNumber);
    cmd->callback([&run, o] {
      run = [o] {
        worldmodel::quantize_folder(o->in, o->out, o->dtype == "int8" ? worldmodel::DType::I8 : worldmodel::DType::BF16,
                                    static_cast<std::size_t>(o->shard_mb * 1e6));
      };
    });
  }
  {
    auto* cmd = group->add_subcommand("average",
                                       "Average model folders of one architecture and vocabulary tensor by tensor (checkpoints of one run, or "
                                       "runs branched from one checkpoint) into a model folder");
    struct Opts {
      std::vector<std::string> in;
      std::vector<double> weights;
      std::string out;
    };
    auto o = std::make_shared<Opts>();
    cmd->add_option("--in", o->in, "model folders (two or more)")->required()->check(CLI::ExistingDirectory);
    cmd->add_option("--weights", o->weights, "one weight per --in folder (normalised; default: the plain mean)");
    cmd->add_option("--out", o->out, "output folder")->required();
    cmd->callback([&run, o] {
      run = [o] {
        if (o->in.size() < 2) throw UsageError("--in: give at least two model folders");
        if (!o->weights.empty() && o->weights.size() != o->in.size()) throw UsageError("--weights: one weight per --in folder");
        worldmodel::average_folders({o->in.begin(), o->in.end()}, o->out, o->weights);
      };
    });
  }
  {
    auto* cmd = app.add_subcommand("forward", "Write float32 logits [T, vocab] (row-major) for a token sequence");
    struct Opts {
      std::string model, adapter, tokens, out;
      bool incremental = false, merge = false, resident = false;
      worldmodel::MatmulPrecision matmul = worldmodel::MatmulPrecision::F32;
      int threads = 1;
    };
    auto o = std::make_shared<Opts>();
    cmd->add_option("--model", o->model, "model folder")->required();
    cmd->add_option("--adapter", o->adapter, "PEFT LoRA adapter folder (adapter_config.json, adapter_model.safetensors)");
    cmd->add_flag("--merge", o->merge, "merge the adapter into F32 weights (default: the weights stay mapped, the adapter runs unmerged)");
    cmd->add_option("--matmul", o->matmul, "what mapped BF16 matrices compute in: f32 (the reference) or bf16 (oneDNN)")
        ->transform(CLI::CheckedTransformer(std::map<std::string, worldmodel::MatmulPrecision>{
                     {"f32", worldmodel::MatmulPrecision::F32}, {"bf16", worldmodel::MatmulPrecision::BF16}}));
    cmd->add_flag("--resident-weights", o->resident, "copy the weights into huge pages instead of mapping them (faster decoding, not shared)");
    cmd->add_option("--tokens", o->tokens, "comma-separated token ids")->required();
    cmd->add_option("--out", o->out, "output .f32 file")->required();
    cmd->add_flag("--incremental", o->incremental, "one token at a time through the KV cache");
    cmd->add_option("--threads", o->threads, "threads")->capture_default_str();
    cmd->callback([&run, o] {
      run = [o] {
        worldmodel::set_num_threads(o->threads);
        const auto ids = parse_ids(o->tokens, "--tokens");
        if (ids.empty()) throw UsageError("--tokens: no ids");
        if (o->merge && o->adapter.empty()) throw UsageError("--merge needs --adapter");
        // Inference reads the weights where they lie, in their stored dtype, unless an adapter
        // is to be merged into them.
        auto model = worldmodel::Model::load(o->model, o->merge      ? worldmodel::WeightStorage::Owned
                                                       : o->resident ? worldmodel::WeightStorage::Resident
                                                                     : worldmodel::WeightStorage::Mapped);
        std::optional<worldmodel::PeftAdapter> adapter;
        if (!o->adapter.empty()) {
          adapter.emplace(worldmodel::PeftAdapter::load(o->adapter, model.config()));
          adapter->apply_to(model, o->merge);
        }
        model.set_matmul_precision(o->matmul);
        const worldmodel::Transformer tf = adapter && !o->merge ? worldmodel::Transformer(model, adapter->lora()) : worldmodel::Transformer(model);
        worldmodel::KvCache cache(model.config(), static_cast<int>(ids.size()));
        worldmodel::RowMatrix logits(static_cast<Eigen::Index>(ids.size()), model.config().vocab_size);
        if (o->incremental) {
          for (std::size_t t = 0; t < ids.size(); ++t)
            logits.row(static_cast<Eigen::Index>(t)) = tf.forward(std::span(ids).subspan(t, 1), cache);
        } else {
          logits = tf.forward(ids, cache);
        }
        std::ofstream out(o->out, std::ios::binary);
        out.write(reinterpret_cast<const char*>(logits.data()), static_cast<std::streamsize>(sizeof(float) * logits.size()));
        if (!out) throw Error(o->out + ": cannot write logits");
      };
    });
  }
}

}  // namespace uniwm::cli
