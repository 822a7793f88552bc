// Seed corpora for the fuzz targets, from a recording of real traffic (uniwm-logger's MCAP):
//   fuzz_seed_corpus RECORDING.mcap CAMPAIGN_DIR
// writes CAMPAIGN_DIR/cdr-corpus (each recorded message, after the type byte of
// fuzz/idl_types.h) and CAMPAIGN_DIR/{backbone,memory,tokenizer}-corpus (each recorded request
// with the K/V blocks that travelled with it, in service_fuzzer's framing). Without seeds the
// service harnesses rarely get a request past CDR decoding; with them they start from requests
// the handlers accept and mutate from there.
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "UniwmPubSubTypes.h"
#include "fuzz/idl_types.h"
#include "recording/mcap.h"
#include "worldmodel/error.h"

namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<std::uint8_t>;

// The request id a recorded request or K/V block carries (0 when it does not decode).
template <class PubSub>
std::uint64_t request_id_of(const Bytes& bytes) {
  eprosima::fastrtps::rtps::SerializedPayload_t payload(static_cast<std::uint32_t>(bytes.size()));
  std::copy(bytes.begin(), bytes.end(), payload.data);
  payload.length = static_cast<std::uint32_t>(bytes.size());
  typename PubSub::type value;
  try {
    return PubSub().deserialize(&payload, &value) ? value.request_id() : 0;
  } catch (...) {
    return 0;
  }
}

void write_seed(const fs::path& dir, const Bytes& bytes) {
  fs::create_directories(dir);
  const std::size_t hash = std::hash<std::string_view>{}(std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
  std::ofstream(dir / std::to_string(hash), std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

// service_fuzzer's framing: two little-endian length bytes before each payload. Returns false
// for a payload too long for them (it would be cut, so it is left out).
bool append_framed(Bytes& out, const Bytes& payload) {
  if (payload.size() > 0xffff) return false;
  out.push_back(static_cast<std::uint8_t>(payload.size() & 0xff));
  out.push_back(static_cast<std::uint8_t>(payload.size() >> 8));
  out.insert(out.end(), payload.begin(), payload.end());
  return true;
}

struct ServiceSeeds {
  std::vector<Bytes> requests;
  std::map<std::uint64_t, std::vector<Bytes>> blocks;  // by request id
};

template <class RequestPubSub>
int write_service_seeds(const ServiceSeeds& seeds, const fs::path& dir) {
  int written = 0;
  for (const auto& rq : seeds.requests) {
    Bytes input;
    if (!append_framed(input, rq)) continue;
    const auto it = seeds.blocks.find(request_id_of<RequestPubSub>(rq));
    bool whole = true;
    if (it != seeds.blocks.end())
      for (const auto& b : it->second) whole = whole && append_framed(input, b);
    if (!whole) continue;
    write_seed(dir, input);
    ++written;
  }
  return written;
}

int run(const fs::path& recording, const fs::path& campaign) {
  const auto file = uniwm::recording::read_mcap(recording, uniwm::recording::McapEnd::MayBeCut);
  std::map<std::string, ServiceSeeds> services = {{"backbone", {}}, {"memory", {}}, {"tokenizer", {}}};
  int cdr = 0;
  for (const auto& m : file.messages) {
    const auto& channel = file.channels.at(m.channel_id);
    const auto& schema = file.schemas.at(channel.schema_id);
    const auto type = std::find(uniwm::fuzz::kIdlTypes.begin(), uniwm::fuzz::kIdlTypes.end(), schema.name);
    if (type != uniwm::fuzz::kIdlTypes.end() && m.data.size() < (std::size_t{1} << 16)) {
      Bytes seed = {static_cast<std::uint8_t>(type - uniwm::fuzz::kIdlTypes.begin())};
      seed.insert(seed.end(), m.data.begin(), m.data.end());
      write_seed(campaign / "cdr-corpus", seed);
      ++cdr;
    }
    for (auto& [name, seeds] : services) {
      if (channel.topic == "rq/uniwm/" + name + "Request") seeds.requests.push_back(m.data);
      if (channel.topic == "rq/uniwm/" + name + "Kv")
        seeds.blocks[request_id_of<uniwm::msg::KvBlockPubSubType>(m.data)].push_back(m.data);
    }
  }
  const int backbone = write_service_seeds<uniwm::msg::BackboneRequestPubSubType>(services["backbone"], campaign / "backbone-corpus");
  const int memory = write_service_seeds<uniwm::msg::MemoryRequestPubSubType>(services["memory"], campaign / "memory-corpus");
  const int tokenizer = write_service_seeds<uniwm::msg::TokenizerRequestPubSubType>(services["tokenizer"], campaign / "tokenizer-corpus");
  std::cout << recording.string() << ": " << file.messages.size() << " messages; seeds: cdr " << cdr << ", backbone " << backbone
            << ", memory " << memory << ", tokenizer " << tokenizer << "\n";
  if (backbone == 0 || memory == 0 || tokenizer == 0) {
    std::cerr << "fuzz_seed_corpus: " << recording.string() << " holds no request for some service (was an episode recorded?)\n";
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: fuzz_seed_corpus RECORDING.mcap CAMPAIGN_DIR\n";
    return 2;
  }
  try {
    return run(argv[1], argv[2]);
  } catch (const uniwm::Error& e) {
    std::cerr << "fuzz_seed_corpus: " << e.what() << "\n";
    return 1;
  }
}
