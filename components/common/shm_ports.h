#pragma once
// Participant ids that never take over a dead process's shared-memory port.
//
// Fast DDS 2.9's shared-memory transport gives each participant the ports of its participant
// id (RTPS port mapping: 7400 + 250 domain + 10 or 11 + 2 id). A node restarted after a
// SIGKILL takes the lowest free id, which is its predecessor's: Fast DDS finds that port's
// segment a "zombie", unlinks it and creates a new one under the same name, without marking the
// old one invalid (the fix, eProsima/Fast-DDS PR #4728, was never merged; 2.9.1 has none). A
// long-lived peer keeps its mapping of the deleted segment, cached by port number, and writes
// every later request into it: the restarted server never hears them and the client waits
// forever (measured: 7 stalls in 11 kill schedules; none with shared memory off).
//
// So a participant takes an id whose ports have no file in the shared-memory directory (a
// dead process's files stay there and mark its ports as taken), starting after the last id
// handed out on this host and domain, so that even ports whose files were cleaned up are
// reused only after every other id has been. Ids are what the explicit
// `wire_protocol().participant_id` sets; Fast DDS then opens exactly those ports.
#include <filesystem>
#include <optional>

namespace uniwm::components {

struct ShmPortRules {
  std::filesystem::path directory = "/dev/shm";
  std::string prefix = "fastrtps";  // Fast DDS 2.x's shared-memory domain name
  int max_ids = 120;                // ids cycled through (each costs nothing)
};

// The ports an id's participant listens on in `domain`: metatraffic and user unicast.
std::pair<int, int> participant_ports(int domain, int participant_id);
// Whether any file of those ports (segment, lock, mutex) is in the directory.
bool ports_in_use(int domain, int participant_id, const ShmPortRules& rules = {});
// The next id after the last one handed out (a small state file under a lock, in the same
// directory) whose ports are free; nullopt when every id is taken or the directory is unusable
// (the caller then leaves the choice to Fast DDS).
std::optional<int> fresh_participant_id(int domain, const ShmPortRules& rules = {});

}  // namespace uniwm::components
