#include "recording/mcap.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "worldmodel/error.h"

namespace uniwm::recording {

namespace {

constexpr char kMagic[8] = {'\x89', 'M', 'C', 'A', 'P', '0', '\r', '\n'};
enum Op : std::uint8_t { kHeader = 0x01, kFooter = 0x02, kSchema = 0x03, kChannel = 0x04, kMessage = 0x05, kDataEnd = 0x0F };

template <class T>
void put(std::string& s, T v) {
  s.append(reinterpret_cast<const char*>(&v), sizeof v);
}
void put_string(std::string& s, const std::string& v) {
  put<std::uint32_t>(s, static_cast<std::uint32_t>(v.size()));
  s += v;
}

// Bounds-checked little-endian reading of one record's body.
class Cursor {
 public:
  Cursor(const char* p, std::size_t n, std::string where) : p_(p), n_(n), where_(std::move(where)) {}
  template <class T>
  T get() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, p_ + at_, sizeof v);
    at_ += sizeof v;
    return v;
  }
  std::string string() {
    const auto len = get<std::uint32_t>();
    need(len);
    std::string s(p_ + at_, len);
    at_ += len;
    return s;
  }
  std::string rest() {
    std::string s(p_ + at_, n_ - at_);
    at_ = n_;
    return s;
  }
  std::size_t left() const { return n_ - at_; }

 private:
  void need(std::size_t k) {
    if (n_ - at_ < k) throw Error(where_ + ": record body ends early");
  }
  const char* p_;
  std::size_t n_, at_ = 0;
  std::string where_;
};

}  // namespace

std::filesystem::path next_free_recording(const std::filesystem::path& dir, const std::string& stem) {
  for (int n = 0;; ++n) {
    const auto path = dir / (n == 0 ? stem + ".mcap" : stem + "-" + std::to_string(n) + ".mcap");
    if (!std::filesystem::exists(path)) return path;
  }
}

McapWriter::McapWriter(const std::filesystem::path& path, const std::string& library) : path_(path) {
  // Exclusive create: an earlier recording under this name is never truncated.
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0)
    throw Error(path.string() + (errno == EEXIST ? ": exists; an MCAP recording is never overwritten" : ": cannot create the MCAP file: ") +
                (errno == EEXIST ? "" : std::strerror(errno)));
  ::close(fd);
  out_.open(path, std::ios::binary | std::ios::trunc);
  if (!out_) throw Error(path.string() + ": cannot create the MCAP file");
  out_.write(kMagic, 8);
  std::string h;
  put_string(h, "");  // profile: none (the channels say cdr / omgidl)
  put_string(h, library);
  record(kHeader, h);
}

McapWriter::~McapWriter() {
  try {
    close();
  } catch (...) {
  }
}

void McapWriter::record(std::uint8_t op, const std::string& body) {
  if (closed_) throw Error(path_.string() + ": MCAP file already closed");
  out_.put(static_cast<char>(op));
  const std::uint64_t len = body.size();
  out_.write(reinterpret_cast<const char*>(&len), 8);
  out_.write(body.data(), static_cast<std::streamsize>(body.size()));
  if (!out_) throw Error(path_.string() + ": write failed");
}

std::uint16_t McapWriter::add_schema(const std::string& name, const std::string& encoding, const std::string& data) {
  const std::uint16_t id = next_schema_++;
  std::string b;
  put<std::uint16_t>(b, id);
  put_string(b, name);
  put_string(b, encoding);
  put_string(b, data);
  record(kSchema, b);
  return id;
}

std::uint16_t McapWriter::add_channel(std::uint16_t schema_id, const std::string& topic, const std::string& encoding,
                                      const std::map<std::string, std::string>& metadata) {
  const std::uint16_t id = next_channel_++;
  std::string b;
  put<std::uint16_t>(b, id);
  put<std::uint16_t>(b, schema_id);
  put_string(b, topic);
  put_string(b, encoding);
  std::string map;
  for (const auto& [k, v] : metadata) put_string(map, k), put_string(map, v);
  put<std::uint32_t>(b, static_cast<std::uint32_t>(map.size()));
  b += map;
  record(kChannel, b);
  return id;
}

void McapWriter::write(const McapMessage& m) {
  std::string b;
  put<std::uint16_t>(b, m.channel_id);
  put<std::uint32_t>(b, m.sequence);
  put<std::uint64_t>(b, m.log_time);
  put<std::uint64_t>(b, m.publish_time);
  b.append(reinterpret_cast<const char*>(m.data.data()), m.data.size());
  record(kMessage, b);
  ++messages_;
}

void McapWriter::flush() { out_.flush(); }

void McapWriter::close() {
  if (closed_) return;
  std::string d;
  put<std::uint32_t>(d, 0);  // data section CRC not computed (allowed: 0)
  record(kDataEnd, d);
  std::string f;
  put<std::uint64_t>(f, 0);  // no summary section
  put<std::uint64_t>(f, 0);
  put<std::uint32_t>(f, 0);
  record(kFooter, f);
  out_.write(kMagic, 8);
  out_.flush();
  closed_ = true;
  if (!out_) throw Error(path_.string() + ": write failed");
}

McapFile read_mcap(const std::filesystem::path& path, McapEnd end) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path.string() + ": cannot open the MCAP file");
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string name = path.string();
  if (bytes.size() < 16 || std::memcmp(bytes.data(), kMagic, 8) != 0) throw Error(name + ": not an MCAP file (bad magic)");
  McapFile f;
  std::size_t at = 8;
  bool header = false, data_end = false, footer = false;
  // The file ends early at `at`: refused, or (MayBeCut, once past the Header) what came before.
  auto ends_early = [&](const std::string& why) {
    if (end == McapEnd::Closed || !header) throw Error(why);
    f.cut_at = at;
    f.cut = why;
    return std::move(f);
  };
  while (at < bytes.size()) {
    const std::string where = name + ": record at offset " + std::to_string(at);
    if (footer) {
      const std::size_t left = bytes.size() - at;
      if (left < 8 && std::memcmp(bytes.data() + at, kMagic, left) == 0) return ends_early(where + ": the closing magic is cut short");
      if (bytes.size() - at != 8 || std::memcmp(bytes.data() + at, kMagic, 8) != 0) throw Error(where + ": expected the closing magic");
      return f;
    }
    if (bytes.size() - at < 9) return ends_early(where + ": truncated record header");
    const auto op = static_cast<std::uint8_t>(bytes[at]);
    std::uint64_t len;
    std::memcpy(&len, bytes.data() + at + 1, 8);
    if (len > bytes.size() - at - 9) return ends_early(where + ": record of " + std::to_string(len) + " bytes runs past the end (truncated file)");
    Cursor c(bytes.data() + at + 9, len, where);
    if (!header && op != kHeader) throw Error(where + ": the first record must be a Header");
    switch (op) {
      case kHeader:
        f.profile = c.string();
        f.library = c.string();
        header = true;
        break;
      case kSchema: {
        McapSchema s;
        s.id = c.get<std::uint16_t>();
        s.name = c.string();
        s.encoding = c.string();
        s.data = c.string();
        f.schemas[s.id] = s;
        break;
      }
      case kChannel: {
        McapChannel ch;
        ch.id = c.get<std::uint16_t>();
        ch.schema_id = c.get<std::uint16_t>();
        ch.topic = c.string();
        ch.message_encoding = c.string();
        const auto map_len = c.get<std::uint32_t>();
        if (map_len > c.left()) throw Error(where + ": channel metadata runs past the record");
        const std::size_t end = c.left() - map_len;
        while (c.left() > end) {
          auto k = c.string();
          ch.metadata[k] = c.string();
        }
        if (ch.schema_id && !f.schemas.count(ch.schema_id)) throw Error(where + ": channel refers to unknown schema " + std::to_string(ch.schema_id));
        f.channels[ch.id] = ch;
        break;
      }
      case kMessage: {
        McapMessage m;
        m.channel_id = c.get<std::uint16_t>();
        m.sequence = c.get<std::uint32_t>();
        m.log_time = c.get<std::uint64_t>();
        m.publish_time = c.get<std::uint64_t>();
        const std::string d = c.rest();
        m.data.assign(d.begin(), d.end());
        if (!f.channels.count(m.channel_id)) throw Error(where + ": message on unknown channel " + std::to_string(m.channel_id));
        f.messages.push_back(std::move(m));
        break;
      }
      case kDataEnd:
        data_end = true;
        break;
      case kFooter:
        if (!data_end) throw Error(where + ": Footer without DataEnd");
        footer = true;
        break;
      default:
        break;  // other records (chunks, indexes, attachments) are allowed and skipped
    }
    at += 9 + len;
  }
  return ends_early(name + (footer ? ": ends after its Footer without the closing magic (truncated file)"
                                   : ": ends without a Footer and closing magic (truncated file)"));
}

}  // namespace uniwm::recording
