// Outputs that are whole or absent. Every file the host writes goes through write_file (each
// write, the flush and the close are checked), every folder an offline command writes through
// OutputDir (written aside, renamed into place on success, removed on failure), so a full disk or
// a thrown error never leaves a truncated file or a half-written folder that looks complete.
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace fringe::io {

// Writes `data` to `path`. A regular file (or a new one) is written to a sibling temporary file
// and renamed over `path`, so readers see the old or the new file, never a part; anything else
// (a device such as /dev/full or /dev/stdout, a FIFO) is written in place. Every error (a short
// write, ENOSPC, EFBIG, EIO at close) throws fringe::Error naming `path`; the temporary file is
// removed then.
void write_file(const std::string &path, const void *data, size_t size);
void write_file(const std::string &path, const std::string &data);

// Encodes `image` by the extension of `path` (cv::imencode) and writes it with write_file. An
// unknown or missing extension, a type the format cannot hold and a failed write throw
// fringe::Error naming `path` and what is wrong.
void write_image(const std::string &path, const cv::Mat &image,
                 const std::vector<int> &params = {});

// A folder that appears complete or not at all. The constructor refuses a target that exists and
// is not a folder, and creates `TARGET.partial-PID` beside it (and the missing parent folders);
// everything is written under path(); commit() moves it into place: a rename when the target does
// not exist or is empty, otherwise each written entry replaces the one of the same name in the
// target (other entries of an existing target are kept). Destroyed without commit() (an error was
// thrown), it removes the temporary folder and the parents it created.
class OutputDir {
  public:
    explicit OutputDir(const std::string &target);
    ~OutputDir();
    OutputDir(const OutputDir &) = delete;
    OutputDir &operator=(const OutputDir &) = delete;

    const std::string &path() const { return temp_; }
    const std::string &target() const { return target_; }
    void commit();

  private:
    std::string target_, temp_;
    std::vector<std::string> created_parents_; // deepest first
    bool committed_ = false;
};

} // namespace fringe::io
