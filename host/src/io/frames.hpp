// Captured frames on disk: frame_0000.png, frame_0001.png, ... (8- or 16-bit grayscale PNG).
#pragma once

#include <opencv2/core.hpp>

#include <memory>
#include <string>
#include <vector>

namespace fringe::io {

struct FrameStack {
    std::vector<cv::Mat> frames; // CV_8U or CV_16U, all the same size and type
    int bits = 8;
    // After pack(): every frame is a view into one contiguous, page-aligned block (frame i at
    // data() + i * frame_bytes()), which the OpenCL path maps without copying.
    std::shared_ptr<unsigned char> storage;
    void pack();
    bool packed() const { return storage != nullptr; }
    const unsigned char *data() const { return storage.get(); }
    size_t frame_bytes() const {
        return frames.empty() ? 0 : frames[0].total() * frames[0].elemSize();
    }
    double full_scale() const { return bits == 16 ? 65535.0 : 255.0; }
    cv::Size size() const { return frames.empty() ? cv::Size() : frames[0].size(); }
};

// Reads one PNG, checking the signature, that it decodes, and that it is one-channel 8- or
// 16-bit. Throws fringe::Error naming the file and the problem.
cv::Mat read_gray_png(const std::string &path);

// The name of frame i: frame_0000.png.
std::string frame_name(int index);

// Reads exactly `count` frames from `dir`; throws fringe::Error naming the file when one is
// missing, unreadable, of another size or bit depth than frame 0, or when the directory holds
// frames beyond the expected count.
FrameStack load_frames(const std::string &dir, int count);
// Writes a stack as frame_NNNN.png (creates dir).
void write_frames(const std::string &dir, const std::vector<cv::Mat> &frames);

} // namespace fringe::io
