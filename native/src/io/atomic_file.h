// Outputs are written to a temporary name in the same folder and renamed into place, so a run
// killed midway never leaves a half-written file under a final name.
#pragma once

#include <functional>
#include <string>

namespace sunshift {

// Calls write(temporary_path), then renames the temporary onto `path`. Creates missing parent
// folders. On any exception the temporary is removed and the exception propagates.
void WriteAtomically(const std::string& path, const std::function<void(const std::string&)>& write);

// Writes a whole text file (JSON reports, COLMAP text) atomically.
void WriteTextAtomically(const std::string& path, const std::string& text);

}  // namespace sunshift
