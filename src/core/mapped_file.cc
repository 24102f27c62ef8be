#include "mapped_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {

MappedFile::MappedFile(const std::string& path, size_t size) : size_(size) {
  if (size == 0) return;  // mmap refuses empty mappings; there is nothing to read
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw Error("cannot open " + path + ": " + std::strerror(errno));
  void* addr = ::mmap(nullptr, size, PROT_READ, MAP_SHARED, fd, 0);
  const int mmap_errno = errno;
  ::close(fd);  // the mapping keeps the file
  if (addr == MAP_FAILED) {
    throw Error("cannot memory-map " + path + ": " + std::strerror(mmap_errno));
  }
  addr_ = addr;
}

MappedFile::~MappedFile() {
  if (addr_ != nullptr) ::munmap(addr_, size_);
}

void MappedFile::Release(size_t offset, size_t length) const {
  if (addr_ == nullptr || offset >= size_) return;
  length = std::min(length, size_ - offset);
  // Whole pages inside the range only: madvise needs a page-aligned start.
  const size_t page = static_cast<size_t>(::sysconf(_SC_PAGESIZE));
  const size_t begin = (offset + page - 1) / page * page, end = (offset + length) / page * page;
  if (end <= begin) return;
  ::madvise(static_cast<unsigned char*>(addr_) + begin, end - begin, MADV_DONTNEED);
}

}  // namespace vprfilter::internal
