#pragma once

#include <fstream>
#include <string>

namespace vprfilter {

// Writes a file under a temporary name beside the target and renames it into place on Commit(),
// after its data are flushed to the disk (fsync; the folder too after the rename), so that the
// target holds either its old or its complete new content even after a power cut.
// If the writer is destroyed without Commit() (error, exception), the temporary is removed and an
// existing file at the target path is left untouched.
class AtomicFileWriter {
 public:
  explicit AtomicFileWriter(std::string path, bool binary = true);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  std::ofstream& stream() { return stream_; }
  // Flushes, checks for write errors (Error naming the file), syncs and renames into place.
  void Commit();

 private:
  std::string path_;
  std::string temp_path_;
  std::ofstream stream_;
  bool committed_ = false;
};

// Convenience: the whole content at once.
void WriteFileAtomically(const std::string& path, const std::string& content);

}  // namespace vprfilter
