#pragma once
// Float buffers that go back to a process-wide pool when released, for the VQGAN's large
// activations (a 448 px feature map is 100 MB): a fresh allocation of that size is a fresh
// mmap whose every page faults and is zeroed by the kernel, which cost more than the
// convolutions themselves. Contents of an acquired buffer are unspecified. Buffers are 64-byte
// aligned: Eigen runs the unaligned head of an array with scalar code and the rest with SIMD
// (exp differs in the last bit between the two), so the alignment must not vary between runs
// for the results to be bit-identical.
#include <cstddef>
#include <memory>

namespace uniwm::worldmodel {

class PooledBuffer {
 public:
  PooledBuffer() = default;
  explicit PooledBuffer(std::size_t size);  // from the pool, or newly allocated
  ~PooledBuffer();
  PooledBuffer(const PooledBuffer& other);
  PooledBuffer& operator=(const PooledBuffer& other);
  PooledBuffer(PooledBuffer&& other) noexcept;
  PooledBuffer& operator=(PooledBuffer&& other) noexcept;

  float* data() { return data_.get(); }
  const float* data() const { return data_.get(); }
  std::size_t size() const { return size_; }
  float& operator[](std::size_t i) { return data_[i]; }
  float operator[](std::size_t i) const { return data_[i]; }
  float* begin() { return data_.get(); }
  float* end() { return data_.get() + size_; }
  const float* begin() const { return data_.get(); }
  const float* end() const { return data_.get() + size_; }

  // Bytes held by the pool's free buffers (for tests); the pool keeps at most kPoolBytes.
  static std::size_t pooled_bytes();
  static constexpr std::size_t kPoolBytes = std::size_t{2} << 30;

 private:
  struct AlignedDelete {
    void operator()(float* p) const noexcept;
  };
  using Storage = std::unique_ptr<float[], AlignedDelete>;
  friend struct PoolAccess;
  void release() noexcept;
  Storage data_;
  std::size_t size_ = 0;
};

}  // namespace uniwm::worldmodel
