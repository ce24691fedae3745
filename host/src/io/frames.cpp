// Frame loading with checks: every way a capture directory can be wrong gets its own message.
#include "io/frames.hpp"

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
    void *mem = nullptr;
    if (posix_memalign(&mem, 4096, (stride * frames.size() + 4095) / 4096 * 4096) != 0)
        throw Error("out of memory packing " + std::to_string(frames.size()) + " frames");
    storage.reset(static_cast<unsigned char *>(mem), [](unsigned char *q) { std::free(q); });
    for (size_t i = 0; i < frames.size(); ++i) {
        cv::Mat view(frames[i].rows, frames[i].cols, frames[i].type(), storage.get() + i * stride);
        frames[i].copyTo(view);
        frames[i] = view;
    }
}

namespace {
std::uint32_t crc32_ieee(const unsigned char *p, size_t n, std::uint32_t crc) {
    static std::uint32_t table[256];
    static bool ready = false;
    if (!ready) {
        for (std::uint32_t i = 0; i < 256; ++i) {
            std::uint32_t c = i;
            for (int k = 0; k < 8; ++k)
                c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
            table[i] = c;
        }
        ready = true;
    }
    for (size_t i = 0; i < n; ++i)
        crc = table[(crc ^ p[i]) & 0xFF] ^ (crc >> 8);
    return crc;
}

// Walks the chunks after the signature, checking lengths and CRCs up to IEND, so a truncated or
// damaged file is reported here in one line (libpng would print its own messages).
void check_png_chunks(std::ifstream &in, const std::string &path) {
    std::vector<unsigned char> buf;
    bool seen_ihdr = false;
    for (;;) {
        unsigned char head[8];
        in.read(reinterpret_cast<char *>(head), 8);
        if (in.gcount() != 8)
            throw Error(path + ": unreadable PNG (truncated: no IEND chunk)");
        const std::uint32_t len = (std::uint32_t(head[0]) << 24) | (std::uint32_t(head[1]) << 16) |
                                  (std::uint32_t(head[2]) << 8) | head[3];
        if (len > 0x7fffffffu)
            throw Error(path + ": unreadable PNG (bad chunk length)");
        buf.resize(size_t(len) + 4);
        std::memcpy(buf.data(), head + 4, 4);
        in.read(reinterpret_cast<char *>(buf.data() + 4), len);
        unsigned char crc[4];
        in.read(reinterpret_cast<char *>(crc), 4);
        if (!in)
            throw Error(path + ": unreadable PNG (truncated inside a chunk)");
        const std::uint32_t want = (std::uint32_t(crc[0]) << 24) | (std::uint32_t(crc[1]) << 16) |
                                   (std::uint32_t(crc[2]) << 8) | crc[3];
        if ((crc32_ieee(buf.data(), buf.size(), 0xFFFFFFFFu) ^ 0xFFFFFFFFu) != want)
            throw Error(path + ": unreadable PNG (chunk CRC mismatch: corrupt data)");
        if (!seen_ihdr && std::memcmp(head + 4, "IHDR", 4))
            throw Error(path + ": unreadable PNG (first chunk is not IHDR)");
        seen_ihdr = true;
        if (!std::memcmp(head + 4, "IEND", 4))
            return;
    }
}
} // namespace

cv::Mat read_gray_png(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    if (!in)
        throw Error(path + ": cannot open (missing or unreadable)");
    unsigned char sig[8] = {0};
    in.read(reinterpret_cast<char *>(sig), 8);
    static const unsigned char kSig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    if (in.gcount() != 8 || std::memcmp(sig, kSig, 8))
        throw Error(path + ": not a PNG file (bad signature)");
    check_png_chunks(in, path);
    in.close();
    cv::Mat m;
    try {
        m = cv::imread(path, cv::IMREAD_UNCHANGED);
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
