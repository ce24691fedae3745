// Reading files named by untrusted input (manifests, frames, calibrations) with the size bounded
// before anything is read: regular files only (a device such as /dev/zero, a FIFO, a directory or
// a socket is refused without reading it), no more bytes than the format and the contract allow.
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

namespace fringe::io {

// Largest manifest, calibration or other text input accepted (16 MiB).
constexpr size_t kMaxTextBytes = size_t(16) << 20;

// Reads the whole regular file `path`. `what` names the contents in errors ("manifest",
// "calibration file"). Throws fringe::Error naming the file when it is missing, not a regular
// file, larger than max_bytes, or unreadable.
std::string read_bounded_text(const std::string &path, const std::string &what,
                              size_t max_bytes = kMaxTextBytes);

// The same for binary files whose bound depends on their header: `limit` receives the first
// bytes of the file (up to 64) and the file size and returns the most bytes the file may hold
// (it may throw fringe::Error itself, e.g. for a header of the wrong size).
std::vector<unsigned char> read_bounded_binary(
    const std::string &path, const std::string &what,
    const std::function<size_t(const unsigned char *head, size_t n, size_t file_size)> &limit);

// Throws fringe::Error unless `name` is a plain file name: not empty, no '/' or '\\', not "." or
// "..", no control characters, at most 255 bytes. Every file a manifest names is a plain name
// inside the folder it is read from (patterns: the manifest's folder; frames: the frames folder),
// so no manifest can make a reader leave that folder. `where` prefixes the message.
void check_plain_name(const std::string &name, const std::string &where);

} // namespace fringe::io
