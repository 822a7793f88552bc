#include "worldmodel/mapped_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <iostream>
#include <utility>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

namespace {

constexpr std::size_t kHugePage = std::size_t{2} << 20;
constexpr std::size_t kReadChunk = std::size_t{64} << 20;

// Closes the descriptor on every path out of the constructor.
struct Descriptor {
  int fd;
  ~Descriptor() {
    if (fd >= 0) ::close(fd);
  }
};

std::string failure(const std::filesystem::path& path, const char* what, int err) {
  return path.string() + ": " + what + ": " + std::strerror(err);
}

// Without transparent huge pages (disabled, or a kernel without them) the copy still works, in
// 4 KiB pages; the user learns why it is not faster.
void warn_without_huge_pages(int err) {
  static std::atomic<bool> warned{false};
  if (!warned.exchange(true))
    std::cerr << "warning: resident weights: the kernel refused transparent huge pages (" << std::strerror(err)
              << "; see /sys/kernel/mm/transparent_hugepage/enabled); the copy uses 4 KiB pages\n";
}

}  // namespace

MappedFile::MappedFile(const std::filesystem::path& path, FileResidency residency) : path_(path), residency_(residency) {
  const Descriptor file{::open(path.c_str(), O_RDONLY | O_CLOEXEC)};
  if (file.fd < 0) throw Error(failure(path, "cannot open", errno));
  struct stat st {};
  if (::fstat(file.fd, &st) != 0) throw Error(failure(path, "cannot stat", errno));
  if (!S_ISREG(st.st_mode)) throw Error(path.string() + ": not a regular file");
  size_ = static_cast<std::size_t>(st.st_size);
  if (size_ == 0) return;
  if (residency == FileResidency::PageCache) {
    void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, file.fd, 0);
    if (p == MAP_FAILED) throw Error(failure(path, "cannot mmap", errno));
    data_ = static_cast<const std::byte*>(p);
    return;
  }
  // An anonymous region one huge page longer than needed, so that the copy starts on a 2 MiB boundary.
  const std::size_t length = (size_ + kHugePage - 1) / kHugePage * kHugePage;
  region_size_ = length + kHugePage;
  region_ = ::mmap(nullptr, region_size_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
  if (region_ == MAP_FAILED) {
    region_ = nullptr;
    throw Error(failure(path, "cannot allocate memory for a resident copy", errno));
  }
  auto* copy = reinterpret_cast<std::byte*>((reinterpret_cast<std::uintptr_t>(region_) + kHugePage - 1) / kHugePage * kHugePage);
  if (::madvise(copy, length, MADV_HUGEPAGE) != 0) warn_without_huge_pages(errno);
  for (std::size_t done = 0; done < size_;) {
    const ssize_t got = ::pread(file.fd, copy + done, std::min(kReadChunk, size_ - done), static_cast<off_t>(done));
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) {
      const int err = got < 0 ? errno : 0;
      release();
      throw Error(got < 0 ? failure(path, "cannot read", err)
                          : path.string() + ": the file ended at byte " + std::to_string(done) + " of " + std::to_string(size_) + " while being read");
    }
    // The page cache's copy of what was read is not needed twice over (a 7B model is 14 GB).
    ::posix_fadvise(file.fd, static_cast<off_t>(done), got, POSIX_FADV_DONTNEED);
    done += static_cast<std::size_t>(got);
  }
  ::mprotect(copy, length, PROT_READ);  // read-only, as a mapping of the file would be
  data_ = copy;
}

MappedFile::~MappedFile() { release(); }

MappedFile::MappedFile(MappedFile&& other) noexcept
    : path_(std::move(other.path_)),
      data_(std::exchange(other.data_, nullptr)),
      size_(std::exchange(other.size_, 0)),
      residency_(other.residency_),
      region_(std::exchange(other.region_, nullptr)),
      region_size_(std::exchange(other.region_size_, 0)) {}

MappedFile& MappedFile::operator=(MappedFile&& other) noexcept {
  if (this != &other) {
    release();
    path_ = std::move(other.path_);
    data_ = std::exchange(other.data_, nullptr);
    size_ = std::exchange(other.size_, 0);
    residency_ = other.residency_;
    region_ = std::exchange(other.region_, nullptr);
    region_size_ = std::exchange(other.region_size_, 0);
  }
  return *this;
}

void MappedFile::release() noexcept {
  if (region_ != nullptr) ::munmap(region_, region_size_);
  else if (data_ != nullptr) ::munmap(const_cast<std::byte*>(data_), size_);
  data_ = nullptr;
  size_ = 0;
  region_ = nullptr;
  region_size_ = 0;
}

}  // namespace uniwm::worldmodel
