// Frame loading with checks: every way a capture directory can be wrong gets its own message.
#include "io/frames.hpp"

#include "core/aligned.hpp"
#include "core/error.hpp"

#include <opencv2/imgcodecs.hpp>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

namespace fringe::io {

namespace fs = std::filesystem;

void FrameStack::pack() {
    if (frames.empty() || packed())
        return;
    const size_t each = frame_bytes();
    const size_t stride = each; // frames back to back: the kernels index frame i at i * pixels
    const size_t bytes = stride * frames.size();
    void *mem = nullptr;
    try {
        mem = core::page_alloc(bytes); // page-aligned, recycled from the previous scan
    } catch (const std::bad_alloc &) {
        throw Error("out of memory packing " + std::to_string(frames.size()) + " frames");
    }
    storage.reset(static_cast<unsigned char *>(mem),
                  [bytes](unsigned char *q) { core::page_free(q, bytes); });
    for (size_t i = 0; i < frames.size(); ++i) {
        cv::Mat view(frames[i].rows, frames[i].cols, frames[i].type(), storage.get() + i * stride);
        frames[i].copyTo(view);
        frames[i] = view;
    }
}

namespace {
// CRC-32 (ISO-HDLC, the PNG chunk CRC), slicing by 8; the tables are built once, thread-safely.
struct CrcTables {
    std::uint32_t t[8][256];
    CrcTables() {
        for (std::uint32_t i = 0; i < 256; ++i) {
            std::uint32_t c = i;
            for (int k = 0; k < 8; ++k)
                c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
            t[0][i] = c;
        }
        for (std::uint32_t i = 0; i < 256; ++i)
            for (int k = 1; k < 8; ++k)
                t[k][i] = (t[k - 1][i] >> 8) ^ t[0][t[k - 1][i] & 0xFF];
    }
};

std::uint32_t crc32_ieee(const unsigned char *p, size_t n, std::uint32_t crc) {
    static const CrcTables tables;
    const auto &t = tables.t;
    for (; n >= 8; p += 8, n -= 8) {
        const std::uint32_t a = crc ^ (std::uint32_t(p[0]) | std::uint32_t(p[1]) << 8 |
                                       std::uint32_t(p[2]) << 16 | std::uint32_t(p[3]) << 24);
        crc = t[7][a & 0xFF] ^ t[6][(a >> 8) & 0xFF] ^ t[5][(a >> 16) & 0xFF] ^ t[4][a >> 24] ^
              t[3][p[4]] ^ t[2][p[5]] ^ t[1][p[6]] ^ t[0][p[7]];
    }
    for (; n > 0; ++p, --n)
        crc = t[0][(crc ^ *p) & 0xFF] ^ (crc >> 8);
    return crc;
}

std::uint32_t be32(const unsigned char *p) {
    return (std::uint32_t(p[0]) << 24) | (std::uint32_t(p[1]) << 16) | (std::uint32_t(p[2]) << 8) |
           p[3];
}

// Walks the chunks of a PNG held in memory: every chunk whole, its CRC right, IHDR first, IEND
// present (a truncated or corrupt file is refused before the decoder sees it).
void check_png_chunks(const std::vector<unsigned char> &f, const std::string &path) {
    static const unsigned char kSig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    if (f.size() < 8 || std::memcmp(f.data(), kSig, 8))
        throw Error(path + ": not a PNG file (bad signature)");
    size_t at = 8;
    bool seen_ihdr = false;
    for (;;) {
        if (f.size() - at < 8)
            throw Error(path + ": unreadable PNG (truncated: no IEND chunk)");
        const std::uint32_t len = be32(&f[at]);
        if (len > 0x7fffffffu)
            throw Error(path + ": unreadable PNG (bad chunk length)");
        if (f.size() - at - 8 < size_t(len) + 4)
            throw Error(path + ": unreadable PNG (truncated inside a chunk)");
        const unsigned char *type = &f[at + 4];
        const std::uint32_t want = be32(&f[at + 8 + len]);
        if ((crc32_ieee(type, size_t(len) + 4, 0xFFFFFFFFu) ^ 0xFFFFFFFFu) != want)
            throw Error(path + ": unreadable PNG (chunk CRC mismatch: corrupt data)");
        if (!seen_ihdr && std::memcmp(type, "IHDR", 4))
            throw Error(path + ": unreadable PNG (first chunk is not IHDR)");
        seen_ihdr = true;
        if (!std::memcmp(type, "IEND", 4))
            return;
        at += 12 + size_t(len);
    }
}
} // namespace

cv::Mat read_gray_png(const std::string &path) {
    // One read: the checks and the decoder work on the same bytes.
    std::FILE *fp = std::fopen(path.c_str(), "rb");
    if (!fp)
        throw Error(path + ": cannot open (missing or unreadable)");
    std::vector<unsigned char> bytes;
    unsigned char chunk[1 << 16];
    size_t got;
    while ((got = std::fread(chunk, 1, sizeof chunk, fp)) > 0) {
        bytes.insert(bytes.end(), chunk, chunk + got);
        if (bytes.size() > (size_t(1) << 31)) {
            std::fclose(fp);
            throw Error(path + ": too large for a frame (over 2 GB)");
        }
    }
    const bool failed = std::ferror(fp) != 0;
    std::fclose(fp);
    if (failed)
        throw Error(path + ": cannot read (I/O error)");
    check_png_chunks(bytes, path);
    cv::Mat m;
    try {
        m = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception &) {
        m.release();
    }
    if (m.empty())
        throw Error(path + ": unreadable PNG (corrupt or truncated data)");
    if (m.channels() != 1)
        throw Error(path + ": has " + std::to_string(m.channels()) +
                    " channels; frames and patterns must be one-channel grayscale");
    if (m.depth() != CV_8U && m.depth() != CV_16U)
        throw Error(path + ": unsupported bit depth (8 or 16 bits per pixel expected)");
    return m;
}

std::string frame_name(int index) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "frame_%04d.png", index);
    return buf;
}

FrameStack load_frames(const std::string &dir, int count) {
    std::error_code ec;
    if (!fs::is_directory(dir, ec))
        throw Error(dir + ": frames directory does not exist");
    FrameStack st;
    for (int i = 0; i < count; ++i) {
        const std::string p = (fs::path(dir) / frame_name(i)).string();
        if (!fs::exists(p, ec))
            throw Error(p + ": missing frame (the pattern set needs " + std::to_string(count) +
                        " frames, frame_0000.png to " + frame_name(count - 1) + ")");
        cv::Mat m = read_gray_png(p);
        if (i == 0) {
            st.bits = m.depth() == CV_16U ? 16 : 8;
        } else {
            if (m.size() != st.frames[0].size())
                throw Error(p + ": size " + std::to_string(m.cols) + "x" + std::to_string(m.rows) +
                            " differs from frame_0000.png (" + std::to_string(st.frames[0].cols) +
                            "x" + std::to_string(st.frames[0].rows) + ")");
            if (m.type() != st.frames[0].type())
                throw Error(p + ": bit depth " + std::to_string(m.depth() == CV_16U ? 16 : 8) +
                            " differs from frame_0000.png (" + std::to_string(st.bits) + ")");
        }
        st.frames.push_back(m);
    }
    st.pack();
    // Frames beyond the set are an error: they mean the capture and the patterns do not match.
    for (const auto &e : fs::directory_iterator(dir, ec)) {
        const std::string name = e.path().filename().string();
        int idx = -1;
        char tail[8] = {0};
        if (std::sscanf(name.c_str(), "frame_%d.%7s", &idx, tail) == 2 &&
            !std::strcmp(tail, "png") && idx >= count)
            throw Error(e.path().string() + ": extra frame (the pattern set has only " +
                        std::to_string(count) + " patterns)");
    }
    return st;
}

void write_frames(const std::string &dir, const std::vector<cv::Mat> &frames) {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec)
        throw Error(dir + ": cannot create the directory (" + ec.message() + ")");
    for (size_t i = 0; i < frames.size(); ++i) {
        const std::string p = (fs::path(dir) / frame_name(static_cast<int>(i))).string();
        if (!cv::imwrite(p, frames[i]))
            throw Error(p + ": cannot write the frame");
    }
}

} // namespace fringe::io
