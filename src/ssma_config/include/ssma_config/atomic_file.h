// Writing a file so that it is replaced whole or not at all: a reader, or the next start
// after a writer was killed (SIGKILL, power loss), finds the previous file or the new one,
// never a part of one.
#pragma once

#include <functional>
#include <iosfwd>
#include <string>

namespace ssma_config {

/// Writes `path` through a temporary file beside it (same directory, so the rename cannot
/// cross file systems; named after this process, so two writers do not share one), which
/// is flushed and fsynced before it is renamed over `path`; the directory is fsynced after.
/// Temporaries of `path` left by writers that died are removed first, so a writer killed
/// mid-save neither breaks the next save nor leaves files piling up. `write` fills the
/// stream and returns false on failure. Returns false, with the reason in `error` when
/// given, and removes the temporary when writing, syncing or renaming failed.
bool writeFileAtomically(const std::string& path, const std::function<bool(std::ostream&)>& write,
                         std::string* error = nullptr);

/// Moves the finished temporary `tmp` over `path`: fsync of `tmp`, rename, fsync of the
/// directory. For writers that cannot write to a stream (e.g. cv::imwrite); `tmp` must be
/// in the directory of `path`. Returns false (reason in `error`) and removes `tmp` on failure.
bool commitTemporary(const std::string& tmp, const std::string& path, std::string* error = nullptr);

/// The temporary name writeFileAtomically uses for `path` in process `pid`.
std::string temporaryPath(const std::string& path, long pid);

/// Removes the temporaries of `path` (temporaryPath) whose process no longer exists;
/// returns how many were removed.
int removeStaleTemporaries(const std::string& path);

}  // namespace ssma_config
