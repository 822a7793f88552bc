// uniwm inspect FILE.safetensors: tensor names, dtypes, shapes and metadata.
#include <iostream>

#include "cli/commands.h"
#include "worldmodel/safetensors.h"

namespace uniwm::cli {

void add_inspect_command(CLI::App& app, Action& run) {
  auto* cmd = app.add_subcommand("inspect", "List the tensors (name, dtype, shape) and metadata of a safetensors file");
  auto path = std::make_shared<std::string>();
  cmd->add_option("file", *path, "safetensors file")->required();
  cmd->callback([&run, path] {
    run = [path] {
      const worldmodel::SafetensorsFile file(*path);
      std::int64_t total = 0;
      for (const auto& [k, v] : file.metadata()) std::cout << "metadata " << k << " = " << v << "\n";
      for (const auto& t : file.tensors()) {
        std::cout << t.name << "\t" << worldmodel::dtype_name(t.dtype) << "\t" << worldmodel::shape_to_string(t.shape) << "\n";
        total += t.numel();
      }
      std::cout << file.tensors().size() << " tensors, " << total << " elements\n";
    };
  });
}

}  // namespace uniwm::cli
