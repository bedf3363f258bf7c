#include "ssma_config/atomic_file.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace ssma_config {

namespace {

const char* kTmpTag = ".tmp";

std::string systemError(const std::string& what, const std::string& path) {
  return what + " " + path + ": " + (errno ? std::strerror(errno) : "write failed");
}

// fsync of the file at `path` through a descriptor of its own: the data an ofstream wrote
// belong to the file, not to the descriptor that wrote them.
bool syncPath(const std::string& path, bool directory, std::string* error) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | (directory ? O_DIRECTORY : 0));
  if (fd < 0) {
    if (error) *error = systemError("cannot open", path);
    return false;
  }
  // Some file systems cannot fsync a directory; the rename has happened either way.
  const bool ok = ::fsync(fd) == 0 || (directory && (errno == EINVAL || errno == ENOTSUP));
  if (!ok && error) *error = systemError("cannot fsync", path);
  ::close(fd);
  return ok;
}

std::string directoryOf(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  return parent.empty() ? "." : parent.string();
}

}  // namespace

std::string temporaryPath(const std::string& path, long pid) { return path + kTmpTag + std::to_string(pid); }

int removeStaleTemporaries(const std::string& path) {
  const std::string prefix = std::filesystem::path(path).filename().string() + kTmpTag;
  int removed = 0;
  try {  // best effort: a directory that cannot be listed leaves its temporaries
    for (const auto& entry : std::filesystem::directory_iterator(directoryOf(path))) {
      const std::string name = entry.path().filename().string();
      if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) continue;
      const std::string digits = name.substr(prefix.size());
      if (digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos) continue;
      const long pid = std::stol(digits);
      // Only a process that does not exist is known to have stopped writing (EPERM: alive).
      if (pid <= 0 || ::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;
      std::error_code ec;
      if (std::filesystem::remove(entry.path(), ec)) ++removed;
    }
  } catch (const std::filesystem::filesystem_error&) {
  }
  return removed;
}

bool commitTemporary(const std::string& tmp, const std::string& path, std::string* error) {
  if (!syncPath(tmp, false, error)) {
    std::remove(tmp.c_str());
    return false;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    if (error) *error = systemError("cannot rename " + tmp + " to", path);
    std::remove(tmp.c_str());
    return false;
  }
  return syncPath(directoryOf(path), true, error);
}

bool writeFileAtomically(const std::string& path, const std::function<bool(std::ostream&)>& write, std::string* error) {
  removeStaleTemporaries(path);
  const std::string tmp = temporaryPath(path, ::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) {
      if (error) *error = systemError("cannot create", tmp);
      return false;
    }
    errno = 0;
    const bool written = write(out) && out.flush();
    out.close();
    if (!written || out.fail()) {
      if (error) *error = systemError("cannot write", tmp);
      std::remove(tmp.c_str());
      return false;
    }
  }
  return commitTemporary(tmp, path, error);
}

}  // namespace ssma_config
