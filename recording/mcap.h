#pragma once
// MCAP recordings (https://mcap.dev): the file format of ROS 2 bags and eProsima DDS Record &
// Replay. Written by hand because no MCAP library is packaged for Debian 12. The writer emits
// an unchunked, unindexed file (magic, Header, Schema/Channel/Message records, DataEnd, Footer,
// magic), which every MCAP reader accepts; the reader validates every record and names the
// offset of the first bad one.
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

namespace uniwm::recording {

struct McapSchema {
  std::uint16_t id = 0;
  std::string name;      // e.g. uniwm::msg::KvBlock
  std::string encoding;  // "omgidl"
  std::string data;      // the IDL text
};

struct McapChannel {
  std::uint16_t id = 0;
  std::uint16_t schema_id = 0;
  std::string topic;
  std::string message_encoding;  // "cdr"
  std::map<std::string, std::string> metadata;
};

struct McapMessage {
  std::uint16_t channel_id = 0;
  std::uint32_t sequence = 0;
  std::uint64_t log_time = 0;      // ns since the epoch, when recorded
  std::uint64_t publish_time = 0;  // ns since the epoch, the writer's source timestamp
  std::vector<std::uint8_t> data;  // the serialized payload as received
};

// The first of DIR/STEM.mcap, DIR/STEM-1.mcap, DIR/STEM-2.mcap, ... that does not exist: a
// recorder restarted into the same folder starts a file of its own and keeps what is there.
std::filesystem::path next_free_recording(const std::filesystem::path& dir, const std::string& stem);

class McapWriter {
 public:
  // Creates `path`; an existing file is never overwritten (throws, naming it).
  explicit McapWriter(const std::filesystem::path& path, const std::string& library = "uniwm");
  ~McapWriter();  // finishes the file if close() was not called
  std::uint16_t add_schema(const std::string& name, const std::string& encoding, const std::string& data);
  std::uint16_t add_channel(std::uint16_t schema_id, const std::string& topic, const std::string& message_encoding,
                            const std::map<std::string, std::string>& metadata = {});
  void write(const McapMessage& m);
  void flush();
  void close();  // DataEnd, Footer, magic
  std::uint64_t messages() const { return messages_; }

 private:
  void record(std::uint8_t op, const std::string& body);
  std::filesystem::path path_;
  std::ofstream out_;
  std::uint16_t next_schema_ = 1, next_channel_ = 0;
  std::uint64_t messages_ = 0;
  bool closed_ = false;
};

struct McapFile {
  std::string profile, library;
  std::map<std::uint16_t, McapSchema> schemas;
  std::map<std::uint16_t, McapChannel> channels;
  std::vector<McapMessage> messages;
  // Read with McapEnd::MayBeCut from a file that ends early: where the intact records end, and
  // why the rest was left (empty: the file was closed properly).
  std::uint64_t cut_at = 0;
  std::string cut;
};

// What read_mcap accepts at the end of a file. A recorder killed mid-write leaves no DataEnd,
// Footer or closing magic, and may stop inside a record: MayBeCut returns every record before
// that point (and says where it stopped) instead of refusing the file.
enum class McapEnd { Closed, MayBeCut };

// Reads and validates a whole file; throws uniwm::Error naming the file and offset.
McapFile read_mcap(const std::filesystem::path& path, McapEnd end = McapEnd::Closed);

}  // namespace uniwm::recording
