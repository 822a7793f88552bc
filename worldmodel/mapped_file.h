#pragma once
// A whole file's bytes, read-only (RAII, move-only): mapped from the page cache (POSIX mmap), or
// copied into the process's own memory in 2 MiB pages.
#include <cstddef>
#include <filesystem>
#include <span>

namespace uniwm::worldmodel {

// Where the bytes lie. PageCache: the file's pages, shared between processes and evictable, in
// 4 KiB pages. HugePages: a private copy in anonymous memory advised for transparent huge
// pages. Streaming gigabytes of weights per token, 4 KiB pages cost a TLB miss every page,
// and the page tables of a 14 GB model no longer fit the caches: a 7B model decodes twice as
// fast from the copy (docs/PERFORMANCE.md). The copy is not shared and cannot be evicted.
enum class FileResidency { PageCache, HugePages };

class MappedFile {
 public:
  MappedFile() = default;
  explicit MappedFile(const std::filesystem::path& path, FileResidency residency = FileResidency::PageCache);
  ~MappedFile();
  MappedFile(MappedFile&& other) noexcept;
  MappedFile& operator=(MappedFile&& other) noexcept;
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  std::span<const std::byte> bytes() const { return {data_, size_}; }
  std::size_t size() const { return size_; }
  FileResidency residency() const { return residency_; }
  const std::filesystem::path& path() const { return path_; }

 private:
  void release() noexcept;
  std::filesystem::path path_;
  const std::byte* data_ = nullptr;
  std::size_t size_ = 0;
  FileResidency residency_ = FileResidency::PageCache;
  void* region_ = nullptr;  // HugePages: the anonymous mapping that holds the copy
  std::size_t region_size_ = 0;
};

}  // namespace uniwm::worldmodel
