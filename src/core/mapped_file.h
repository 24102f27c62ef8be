#pragma once

// A whole file mapped read-only (internal): descriptor store shards and place database files are
// read through it, so their rows are paged in on use instead of copied into memory.

#include <cstddef>
#include <string>

namespace vprfilter::internal {

class MappedFile {
 public:
  // Maps the first `size` bytes of `path`; Error naming the file when it cannot.
  MappedFile(const std::string& path, size_t size);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  const unsigned char* bytes() const { return static_cast<const unsigned char*>(addr_); }
  size_t size() const { return size_; }
  // Drops the pages of [offset, offset + length) from this process's memory (they are read again
  // from the file, usually the page cache, when next used): a pass over a large file does not
  // leave it all resident.
  void Release(size_t offset, size_t length) const;

 private:
  void* addr_ = nullptr;
  size_t size_ = 0;
};

}  // namespace vprfilter::internal
