// Frame loading with checks: every way a capture directory can be wrong gets its own message.
#include "io/frames.hpp"

#include "core/aligned.hpp"
#include "core/error.hpp"
#include "io/bounded_read.hpp"

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cctype>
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

namespace {

std::uint32_t le32(const unsigned char *p) {
    return std::uint32_t(p[0]) | std::uint32_t(p[1]) << 8 | std::uint32_t(p[2]) << 16 |
           std::uint32_t(p[3]) << 24;
}
unsigned le16(const unsigned char *p) {
    return unsigned(p[0]) | unsigned(p[1]) << 8;
}

// What a frame file's header says, read before the file is.
struct Header {
    bool known = false; // PNG or BMP: the bound comes from the header
    bool png = false;
    long long width = 0, height = 0;
    int bits_per_pixel = 0; // all channels
};

Header parse_header(const unsigned char *h, size_t n, const std::string &path, bool png_only) {
    static const unsigned char kSig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    Header r;
    if (n >= 8 && !std::memcmp(h, kSig, 8)) {
        if (n < 33 || be32(h + 8) != 13 || std::memcmp(h + 12, "IHDR", 4))
            throw Error(path + ": unreadable PNG (first chunk is not IHDR)");
        r.known = r.png = true;
        r.width = be32(h + 16);
        r.height = be32(h + 20);
        const int depth = h[24], type = h[25];
        const int channels = type == 2 ? 3 : type == 4 ? 2 : type == 6 ? 4 : 1;
        r.bits_per_pixel = depth * channels;
    } else if (png_only) {
        throw Error(path + ": not a PNG file (bad signature)");
    } else if (n >= 30 && h[0] == 'B' && h[1] == 'M') {
        const std::uint32_t dib = le32(h + 14);
        r.known = true;
        if (dib == 12) {
            r.width = le16(h + 18);
            r.height = le16(h + 20);
            r.bits_per_pixel = static_cast<int>(le16(h + 24));
        } else if (dib >= 40) {
            r.width = static_cast<std::int32_t>(le32(h + 18));
            r.height = std::llabs(static_cast<std::int32_t>(le32(h + 22)));
            r.bits_per_pixel = static_cast<int>(le16(h + 28));
        } else {
            throw Error(path + ": unreadable BMP (unknown header size " + std::to_string(dib) +
                        ")");
        }
        if (r.bits_per_pixel < 1 || r.bits_per_pixel > 64)
            throw Error(path + ": unreadable BMP (" + std::to_string(r.bits_per_pixel) +
                        " bits per pixel)");
    }
    if (r.known && (r.width < 1 || r.height < 1 || r.width > 65535 || r.height > 65535))
        throw Error(path + ": the header claims a " + std::to_string(r.width) + "x" +
                    std::to_string(r.height) + " image (1..65535 per side)");
    return r;
}

std::string size_str(long long w, long long h) {
    return std::to_string(w) + "x" + std::to_string(h);
}

void check_camera_size(long long w, long long h, const FrameCheck &check, const std::string &path) {
    if (check.camera.empty() || (w == check.camera.width && h == check.camera.height))
        return;
    throw Error(path + ": frame is " + size_str(w, h) + " but the calibrated camera" +
                (check.calib.empty() ? std::string() : " (" + check.calib + ")") + " is " +
                size_str(check.camera.width, check.camera.height));
}

// One bounded read, then the checks and the decoder on the same bytes.
cv::Mat read_frame(const std::string &path, const FrameCheck &check, bool png_only) {
    Header hdr;
    const std::vector<unsigned char> bytes = read_bounded_binary(
        path, png_only ? "PNG" : "frame",
        [&](const unsigned char *h, size_t n, size_t file_size) -> size_t {
            if (file_size == 0)
                throw Error(path + ": empty file (not an image)");
            hdr = parse_header(h, n, path, png_only);
            constexpr size_t kSlack = size_t(1) << 20; // ancillary chunks, palettes, metadata
            if (hdr.known) {
                check_camera_size(hdr.width, hdr.height, check, path);
                const size_t row =
                    (static_cast<size_t>(hdr.width) * static_cast<size_t>(hdr.bits_per_pixel) + 7) /
                        8 +
                    4; // filter byte / row padding
                // Twice the raw pixels: no real encoder's output comes near (stored deflate
                // blocks and RLE add a few per cent at worst).
                return 2 * row * static_cast<size_t>(hdr.height) + kSlack;
            }
            // Other formats (TIFF, PNM, JPEG, ...): bounded by the calibrated camera size at 8
            // bytes per pixel, or by the largest frame the contract allows.
            if (!check.camera.empty())
                return 8 * static_cast<size_t>(check.camera.area()) + kSlack;
            return (size_t(512) << 20) + kSlack;
        });
    if (hdr.png)
        check_png_chunks(bytes, path);
    cv::Mat m;
    try {
        m = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception &) {
        m.release();
    }
    if (m.empty())
        throw Error(path + (hdr.png ? ": unreadable PNG (corrupt or truncated data)"
                                    : ": unreadable image (not a format OpenCV decodes, or "
                                      "corrupt)"));
    if (m.channels() != 1)
        throw Error(path + ": has " + std::to_string(m.channels()) +
                    " channels; frames and patterns must be one-channel grayscale");
    if (m.depth() != CV_8U && m.depth() != CV_16U)
        throw Error(path + ": unsupported bit depth (8 or 16 bits per pixel expected)");
    check_camera_size(m.cols, m.rows, check, path);
    return m;
}

bool is_image_name(const std::string &name) {
    const size_t dot = name.rfind('.');
    if (dot == std::string::npos)
        return false;
    std::string ext = name.substr(dot + 1);
    for (char &c : ext)
        c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    for (const char *e : {"png", "bmp", "dib", "tif", "tiff", "pgm", "pnm", "ppm", "pbm", "jpg",
                          "jpeg", "jp2", "webp", "exr", "hdr", "pic", "ras", "sr", "pfm"})
        if (ext == e)
            return true;
    return false;
}

} // namespace

cv::Mat read_gray_png(const std::string &path) {
    return read_frame(path, FrameCheck{}, true);
}

cv::Mat read_gray_frame(const std::string &path, const FrameCheck &check) {
    return read_frame(path, check, false);
}

std::string frame_name(int index) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "frame_%04d.png", index);
    return buf;
}

FrameStack load_frames(const std::string &dir, int count) {
    return load_frames(dir, count, FrameFiles{}, FrameCheck{});
}

FrameStack load_frames(const std::string &dir, int count, const FrameFiles &names,
                       const FrameCheck &check) {
    std::error_code ec;
    if (!fs::is_directory(dir, ec))
        throw Error(dir + ": frames directory does not exist");
    const bool named = !names.files.empty();
    if (named && static_cast<int>(names.files.size()) != count)
        throw Error(dir + ": the manifest names " + std::to_string(names.files.size()) +
                    " frame files for " + std::to_string(count) + " frames");
    auto name_of = [&](int i) {
        return named ? names.files[static_cast<size_t>(i)] : frame_name(i);
    };
    FrameStack st;
    for (int i = 0; i < count; ++i) {
        const std::string name = name_of(i);
        check_plain_name(name, dir + ": frame " + std::to_string(i));
        const std::string p = (fs::path(dir) / name).string();
        if (!fs::exists(p, ec))
            throw Error(p + ": missing frame" +
                        (named ? " (frame " + std::to_string(i) + " of the manifest's \"frames\")"
                               : " (the pattern set needs " + std::to_string(count) +
                                     " frames, frame_0000.png to " + frame_name(count - 1) + ")"));
        cv::Mat m = read_frame(p, check, !named);
        if (i == 0) {
            st.bits = m.depth() == CV_16U ? 16 : 8;
        } else {
            if (m.size() != st.frames[0].size())
                throw Error(p + ": size " + size_str(m.cols, m.rows) + " differs from " +
                            name_of(0) + " (" + size_str(st.frames[0].cols, st.frames[0].rows) +
                            ")");
            if (m.type() != st.frames[0].type())
                throw Error(p + ": bit depth " + std::to_string(m.depth() == CV_16U ? 16 : 8) +
                            " differs from " + name_of(0) + " (" + std::to_string(st.bits) + ")");
        }
        st.frames.push_back(m);
    }
    st.pack();
    // Frames beyond the set are an error: they mean the capture and the patterns do not match.
    // With named files, every image file of the folder is a frame or named as ignored.
    for (const auto &e : fs::directory_iterator(dir, ec)) {
        const std::string name = e.path().filename().string();
        if (named) {
            if (!is_image_name(name) ||
                std::find(names.files.begin(), names.files.end(), name) != names.files.end() ||
                std::find(names.ignored.begin(), names.ignored.end(), name) != names.ignored.end())
                continue;
            throw Error(e.path().string() +
                        ": image file not named in the manifest's \"frames\" (give it the role "
                        "\"ignore\" if it is not part of the capture)");
        }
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
