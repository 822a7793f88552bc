#include "worldmodel/buffer_pool.h"

#include <algorithm>
#include <map>
#include <mutex>
#include <new>

namespace uniwm::worldmodel {

namespace {

constexpr std::align_val_t kAlignment{64};

}  // namespace

void PooledBuffer::AlignedDelete::operator()(float* p) const noexcept { ::operator delete[](p, kAlignment); }

struct PoolAccess {
  using Storage = PooledBuffer::Storage;
};

namespace {

struct Pool {
  std::mutex mutex;
  std::multimap<std::size_t, PoolAccess::Storage> free;  // by size
  std::size_t bytes = 0;
};

Pool& pool() {
  static Pool* p = new Pool();  // never destroyed: buffers may be released during exit
  return *p;
}

}  // namespace

PooledBuffer::PooledBuffer(std::size_t size) : size_(size) {
  if (size == 0) return;
  {
    Pool& p = pool();
    std::lock_guard<std::mutex> lock(p.mutex);
    auto it = p.free.find(size);
    if (it != p.free.end()) {
      data_ = std::move(it->second);
      p.free.erase(it);
      p.bytes -= size * sizeof(float);
      return;
    }
  }
  // Not value-initialised: no zeroing pass.
  data_.reset(static_cast<float*>(::operator new[](size * sizeof(float), kAlignment)));
}

PooledBuffer::~PooledBuffer() { release(); }

void PooledBuffer::release() noexcept {
  if (!data_) return;
  Pool& p = pool();
  std::lock_guard<std::mutex> lock(p.mutex);
  const std::size_t bytes = size_ * sizeof(float);
  if (p.bytes + bytes <= kPoolBytes) {
    p.free.emplace(size_, std::move(data_));
    p.bytes += bytes;
  }
  data_.reset();
  size_ = 0;
}

PooledBuffer::PooledBuffer(const PooledBuffer& other) : PooledBuffer(other.size_) {
  std::copy_n(other.data(), other.size_, data());
}

PooledBuffer& PooledBuffer::operator=(const PooledBuffer& other) {
  if (this != &other) *this = PooledBuffer(other);
  return *this;
}

PooledBuffer::PooledBuffer(PooledBuffer&& other) noexcept : data_(std::move(other.data_)), size_(other.size_) {
  other.size_ = 0;
}

PooledBuffer& PooledBuffer::operator=(PooledBuffer&& other) noexcept {
  if (this != &other) {
    release();
    data_ = std::move(other.data_);
    size_ = other.size_;
    other.size_ = 0;
  }
  return *this;
}

std::size_t PooledBuffer::pooled_bytes() {
  Pool& p = pool();
  std::lock_guard<std::mutex> lock(p.mutex);
  return p.bytes;
}

}  // namespace uniwm::worldmodel
