// Bounded reads: open without blocking (a FIFO must not hang us), fstat the open descriptor (no
// race between the check and the read), refuse what is not a regular file, bound the size first.
#include "io/bounded_read.hpp"

#include "core/error.hpp"

#include <cerrno>
#include <cstring>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace fringe::io {

namespace {

std::string mib(size_t bytes) {
    const double m = static_cast<double>(bytes) / (1024.0 * 1024.0);
    char buf[48];
    std::snprintf(buf, sizeof buf, m >= 10 ? "%.0f MiB" : "%.1f MiB", m);
    return buf;
}

struct Fd {
    int fd = -1;
    ~Fd() {
        if (fd >= 0)
            ::close(fd);
    }
};

// Opens `path` and returns its size; throws for anything but a readable regular file.
size_t open_regular(Fd &f, const std::string &path, const std::string &what) {
    f.fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC | O_NOCTTY);
    if (f.fd < 0) {
        const int e = errno;
        if (e == ENOENT || e == ENOTDIR)
            throw Error(path + ": cannot open " + what + " (no such file)");
        throw Error(path + ": cannot open " + what + " (" + std::strerror(e) + ")");
    }
    struct stat st {};
    if (::fstat(f.fd, &st) != 0)
        throw Error(path + ": cannot open " + what + " (" + std::strerror(errno) + ")");
    if (S_ISDIR(st.st_mode))
        throw Error(path + ": the " + what + " is a directory, not a file");
    if (!S_ISREG(st.st_mode))
        throw Error(path + ": the " + what +
                    " is not a regular file (a device, FIFO or socket is not read)");
    return static_cast<size_t>(st.st_size);
}

// Reads exactly `size` bytes (the size fstat gave); a file that grows or shrinks meanwhile is an
// error, so the bound holds whatever happens to the file.
void read_exact(int fd, unsigned char *out, size_t size, const std::string &path,
                const std::string &what) {
    size_t got = 0;
    while (got < size) {
        const ssize_t n = ::read(fd, out + got, size - got);
        if (n < 0 && errno == EINTR)
            continue;
        if (n < 0)
            throw Error(path + ": cannot read the " + what + " (" + std::strerror(errno) + ")");
        if (n == 0)
            throw Error(path + ": the " + what + " shrank while it was read");
        got += static_cast<size_t>(n);
    }
    unsigned char extra;
    ssize_t n;
    while ((n = ::read(fd, &extra, 1)) < 0 && errno == EINTR) {
    }
    if (n > 0)
        throw Error(path + ": the " + what + " grew while it was read");
}

} // namespace

std::string read_bounded_text(const std::string &path, const std::string &what, size_t max_bytes) {
    Fd f;
    const size_t size = open_regular(f, path, what);
    if (size > max_bytes)
        throw Error(path + ": the " + what + " is " + mib(size) + ", more than the " +
                    mib(max_bytes) + " allowed");
    std::string s(size, '\0');
    read_exact(f.fd, reinterpret_cast<unsigned char *>(s.data()), size, path, what);
    return s;
}

std::vector<unsigned char>
read_bounded_binary(const std::string &path, const std::string &what,
                    const std::function<size_t(const unsigned char *, size_t, size_t)> &limit) {
    Fd f;
    const size_t size = open_regular(f, path, what);
    unsigned char head[64];
    const size_t n = std::min(size, sizeof head);
    if (::pread(f.fd, head, n, 0) != static_cast<ssize_t>(n))
        throw Error(path + ": cannot read the " + what + " (" + std::strerror(errno) + ")");
    const size_t max_bytes = limit(head, n, size);
    if (size > max_bytes)
        throw Error(path + ": the " + what + " is " + mib(size) +
                    ", more than its header allows (" + mib(max_bytes) + ")");
    std::vector<unsigned char> bytes(size);
    read_exact(f.fd, bytes.data(), size, path, what);
    return bytes;
}

void check_plain_name(const std::string &name, const std::string &where) {
    bool control = false;
    for (unsigned char c : name)
        control |= c < 0x20 || c == 0x7f;
    if (name.empty() || name == "." || name == ".." || name.size() > 255 ||
        name.find('/') != std::string::npos || name.find('\\') != std::string::npos || control)
        throw Error(where + ": \"" + (control ? std::string("(control characters)") : name) +
                    "\" is not a plain file name (files are named inside their folder: no '/', "
                    "no '..')");
}

} // namespace fringe::io
