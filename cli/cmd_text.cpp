// uniwm text {train, encode, decode}: the byte-level BPE text tokenizer.
#include <fstream>
#include <iostream>

#include "cli/commands.h"
#include "cli/io_util.h"
#include "worldmodel/bpe_tokenizer.h"
#include "worldmodel/error.h"

namespace uniwm::cli {

void add_text_commands(CLI::App& app, Action& run) {
  auto* group = app.add_subcommand("text", "Byte-level BPE text tokenizer: train, encode, decode");
  group->require_subcommand(1);
  {
    auto* cmd = group->add_subcommand("train", "Learn a BPE vocabulary and write a Hugging Face tokenizer.json");
    struct Opts {
      std::string corpus, out;
      int vocab_size = 1024;
      std::vector<std::string> specials;
    };
    auto o = std::make_shared<Opts>();
    cmd->add_option("--corpus", o->corpus, "training text file")->required()->check(CLI::ExistingFile);
    cmd->add_option("--vocab-size", o->vocab_size, "vocabulary size (>= 256 + specials)")->capture_default_str();
    cmd->add_option("--out", o->out, "output tokenizer.json")->required();
    cmd->add_option("--special", o->specials, "special tokens (repeatable)");
    cmd->callback([&run, o] {
      run = [o] {
        std::ifstream in(o->corpus, std::ios::binary);
        if (!in) throw Error(o->corpus + ": cannot open corpus");
        const auto tok = worldmodel::BpeTokenizer::train(read_all(in), o->vocab_size, o->specials);
        tok.save(o->out);
        std::cerr << "wrote " << o->out << " (" << tok.vocab_size() << " tokens, " << tok.merges() << " merges)\n";
      };
    });
  }
  {
    auto* cmd = group->add_subcommand("encode", "Text on stdin to comma-separated ids on stdout");
    auto path = std::make_shared<std::string>();
    cmd->add_option("--tokenizer", *path, "tokenizer.json")->required();
    cmd->callback([&run, path] {
      run = [path] {
        const auto tok = worldmodel::BpeTokenizer::load(*path);
        std::cout << join_ids(tok.encode(read_all(std::cin))) << "\n";
      };
    });
  }
  {
    auto* cmd = group->add_subcommand("decode", "Comma-separated ids on stdin to text (raw bytes) on stdout");
    auto path = std::make_shared<std::string>();
    cmd->add_option("--tokenizer", *path, "tokenizer.json")->required();
    cmd->callback([&run, path] {
      run = [path] {
        const auto tok = worldmodel::BpeTokenizer::load(*path);
        const std::string bytes = tok.decode(parse_ids(read_all(std::cin), "stdin"));
        std::cout.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
        std::cout.flush();
      };
    });
  }
}

}  // namespace uniwm::cli
