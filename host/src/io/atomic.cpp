// Whole-or-absent files and folders: see atomic.hpp.
#include "io/atomic.hpp"

#include "core/error.hpp"

#include <opencv2/imgcodecs.hpp>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace fringe::io {

namespace fs = std::filesystem;

namespace {

std::string errno_text(int e) {
    return std::strerror(e);
}

// Writes all of `data` to `fd`; returns 0 or the errno of the failing write.
int write_all(int fd, const char *data, size_t size) {
    while (size > 0) {
        const ssize_t n = ::write(fd, data, size);
        if (n < 0) {
            if (errno == EINTR)
                continue;
            return errno;
        }
        if (n == 0)
            return EIO;
        data += n;
        size -= static_cast<size_t>(n);
    }
    return 0;
}

// The folder part of `path` for a sibling name ("" is the current folder).
std::string sibling(const std::string &path, const std::string &suffix) {
    const fs::path p(path);
    const fs::path dir = p.parent_path();
    const std::string name = "." + p.filename().string() + suffix;
    return dir.empty() ? name : (dir / name).string();
}

} // namespace

void write_file(const std::string &path, const void *data, size_t size) {
    const char *bytes = static_cast<const char *>(data);
    std::string target = path;
    struct stat st {};
    const bool exists = ::stat(path.c_str(), &st) == 0;
    if (exists && S_ISDIR(st.st_mode))
        throw Error(path + ": is a folder, not a file");
    if (exists && !S_ISREG(st.st_mode)) {
        // A device or a FIFO: no rename over it (as root that would replace /dev/full).
        const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
        if (fd < 0)
            throw Error(path + ": cannot open for writing (" + errno_text(errno) + ")");
        int e = write_all(fd, bytes, size);
        if (::close(fd) != 0 && e == 0)
            e = errno;
        if (e != 0)
            throw Error(path + ": write failed (" + errno_text(e) + ")");
        return;
    }
    struct stat lst {};
    if (exists && ::lstat(path.c_str(), &lst) == 0 && S_ISLNK(lst.st_mode)) {
        std::error_code ec;
        const fs::path real = fs::canonical(path, ec); // replace the file, keep the link
        if (!ec)
            target = real.string();
    }
    const std::string temp = sibling(target, ".tmp-" + std::to_string(::getpid()));
    const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
    if (fd < 0)
        throw Error(path + ": cannot create (" + errno_text(errno) + ")");
    int e = write_all(fd, bytes, size);
    if (e == 0 && exists && ::fchmod(fd, st.st_mode & 07777) != 0)
        e = errno;
    if (::close(fd) != 0 && e == 0)
        e = errno;
    if (e == 0 && ::rename(temp.c_str(), target.c_str()) != 0)
        e = errno;
    if (e != 0) {
        ::unlink(temp.c_str());
        throw Error(path + ": write failed (" + errno_text(e) + ")");
    }
}

void write_file(const std::string &path, const std::string &data) {
    write_file(path, data.data(), data.size());
}

void write_image(const std::string &path, const cv::Mat &image, const std::vector<int> &params) {
    const std::string ext = fs::path(path).extension().string();
    if (ext.empty())
        throw Error(path + ": no file extension to choose the picture format from (.png, .jpg, "
                           ".tiff, ...)");
    std::vector<unsigned char> buf;
    bool ok = false;
    try {
        ok = cv::imencode(ext, image, buf, params);
    } catch (const cv::Exception &) {
        throw Error(path + ": cannot encode a " + std::to_string(image.cols) + "x" +
                    std::to_string(image.rows) + " picture as '" + ext +
                    "' (unknown extension or a type the format cannot hold)");
    }
    if (!ok)
        throw Error(path + ": cannot encode the picture as '" + ext + "'");
    write_file(path, buf.data(), buf.size());
}

OutputDir::OutputDir(const std::string &target) : target_(target) {
    if (target.empty())
        throw Error("output folder: empty name");
    std::string abs = fs::absolute(fs::path(target)).lexically_normal().string();
    while (abs.size() > 1 && abs.back() == '/')
        abs.pop_back();
    if (abs == "/")
        throw Error(target + ": cannot write into the root folder as an output folder");
    std::error_code ec;
    const fs::file_status ls = fs::symlink_status(abs, ec);
    if (fs::is_symlink(ls)) {
        if (!fs::is_directory(abs, ec))
            throw Error(target + ": exists and is not a folder");
        abs = fs::canonical(abs, ec).string();
    } else if (fs::exists(ls) && !fs::is_directory(ls)) {
        throw Error(target + ": exists and is not a folder");
    }
    const fs::path final_path(abs);
    for (fs::path p = final_path.parent_path(); !p.empty() && !fs::exists(p, ec);
         p = p.parent_path()) {
        created_parents_.push_back(p.string());
        if (p == p.parent_path())
            break;
    }
    fs::create_directories(final_path.parent_path(), ec);
    if (ec)
        throw Error(target + ": cannot create the parent folder " +
                    final_path.parent_path().string() + " (" + ec.message() + ")");
    temp_ = abs + ".partial-" + std::to_string(::getpid());
    fs::remove_all(temp_, ec);
    if (!fs::create_directory(temp_, ec) || ec) {
        const std::string why = ec ? ec.message() : "exists";
        for (const auto &p : created_parents_)
            fs::remove(p, ec);
        throw Error(target + ": cannot create the folder " + temp_ + " (" + why + ")");
    }
    target_ = abs;
}

void OutputDir::commit() {
    std::error_code ec;
    if (!fs::exists(target_, ec) || (fs::is_directory(target_, ec) && fs::is_empty(target_, ec))) {
        if (::rename(temp_.c_str(), target_.c_str()) != 0)
            throw Error(target_ + ": cannot move the finished output into place (" +
                        errno_text(errno) + ")");
        committed_ = true;
        return;
    }
    // An existing folder with other files: each entry replaces its namesake.
    for (const auto &entry : fs::directory_iterator(temp_)) {
        const fs::path dest = fs::path(target_) / entry.path().filename();
        const bool dir_involved = entry.is_directory(ec) || fs::is_directory(dest, ec);
        if (dir_involved && fs::exists(fs::symlink_status(dest, ec)))
            fs::remove_all(dest, ec);
        if (::rename(entry.path().c_str(), dest.c_str()) != 0)
            throw Error(dest.string() + ": cannot move the finished output into place (" +
                        errno_text(errno) + ")");
    }
    fs::remove_all(temp_, ec);
    committed_ = true;
}

OutputDir::~OutputDir() {
    if (committed_)
        return;
    std::error_code ec;
    fs::remove_all(temp_, ec);
    for (const auto &p : created_parents_)
        fs::remove(p, ec); // only when empty
}

} // namespace fringe::io
