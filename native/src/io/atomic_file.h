// Outputs are written to a temporary name in the same folder and renamed into place, so a run
// killed midway never leaves a half-written file under a final name.
#pragma once

#include <cstddef>
#include <functional>
#include <string>

namespace sunshift {

// Calls write(temporary_path), then renames the temporary onto `path`. Creates missing parent
// folders. On any exception the temporary is removed and the exception propagates. The temporary
// is ".<stem>.tmp<pid>_<n><ext>" beside `path`; the first write into a folder in a process first
// removes the stale temporaries there (RemoveStaleTemporaries).
void WriteAtomically(const std::string& path, const std::function<void(const std::string&)>& write);

// Removes, in `folder` (not below it), the temporaries WriteAtomically left when its process was
// killed: files named ".<stem>.tmp<pid>_<n><ext>" whose pid is no running process on this machine.
// Temporaries of live processes (a concurrent run) and every other file are left alone. A folder
// shared with another machine or PID namespace could hold a live writer's temporary whose pid is
// free here: that is not supported. Returns how many files were removed; errors are ignored.
size_t RemoveStaleTemporaries(const std::string& folder);

// Writes a whole text file (JSON reports, COLMAP text) atomically.
void WriteTextAtomically(const std::string& path, const std::string& text);

}  // namespace sunshift
