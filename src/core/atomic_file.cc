#include "vprfilter/core/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <system_error>
#include <utility>

#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

// The temporary lives in the target's folder so that the final rename stays on one file system
// (and is therefore atomic); pid + random suffix keeps concurrent writers of one path apart.
std::string TempNameFor(const std::string& path) {
  std::random_device rd;
  const uint64_t random = (static_cast<uint64_t>(rd()) << 32) ^ rd();
  char suffix[32];
  std::snprintf(suffix, sizeof(suffix), "%016llx", static_cast<unsigned long long>(random));
  return path + ".tmp-" + std::to_string(::getpid()) + "-" + suffix;
}

// Waits until the file's data are on the disk. Without it a power cut shortly after the rename
// can leave the new name with empty or partial content on ext4 and XFS, so "all or nothing" would
// hold only for the process dying, not the machine (a robot's battery).
void SyncToDisk(const std::string& temp_path, const std::string& path) {
  const int fd = ::open(temp_path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0 || ::fsync(fd) != 0) {
    const int error = errno;
    if (fd >= 0) ::close(fd);
    throw Error("cannot write " + path + ": flushing temporary " + temp_path +
                " to the disk failed: " + std::strerror(error));
  }
  ::close(fd);
}

// Makes the rename itself durable. Some file systems cannot sync a folder (EINVAL): the content
// is already safe then, so failures here are not errors.
void SyncFolderOf(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  const int fd = ::open(parent.empty() ? "." : parent.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

}  // namespace

AtomicFileWriter::AtomicFileWriter(std::string path, bool binary)
    : path_(std::move(path)), temp_path_(TempNameFor(path_)) {
  const auto mode =
      binary ? std::ios::out | std::ios::trunc | std::ios::binary : std::ios::out | std::ios::trunc;
  stream_.open(temp_path_, mode);
  if (!stream_) {
    throw Error("cannot open " + path_ + " for writing (temporary " + temp_path_ +
                "): " + std::strerror(errno));
  }
}

AtomicFileWriter::~AtomicFileWriter() {
  if (committed_) return;
  // Not committed: an exception or early return left the content incomplete; the target keeps
  // its previous content (if any).
  if (stream_.is_open()) stream_.close();
  std::error_code ec;
  std::filesystem::remove(temp_path_, ec);
}

void AtomicFileWriter::Commit() {
  if (committed_) throw Error("internal: " + path_ + " committed twice");
  stream_.flush();
  const bool write_ok = static_cast<bool>(stream_);
  stream_.close();
  if (!write_ok || stream_.fail()) {
    throw Error("cannot write " + path_ + " (writing temporary " + temp_path_ +
                " failed; disk full or permission denied?)");
  }
  SyncToDisk(temp_path_, path_);
  std::error_code ec;
  std::filesystem::rename(temp_path_, path_, ec);
  if (ec) {
    throw Error("cannot write " + path_ + ": renaming " + temp_path_ +
                " into place failed: " + ec.message());
  }
  committed_ = true;
  SyncFolderOf(path_);
}

void WriteFileAtomically(const std::string& path, const std::string& content) {
  AtomicFileWriter writer(path);
  writer.stream().write(content.data(), static_cast<std::streamsize>(content.size()));
  writer.Commit();
}

}  // namespace vprfilter
