// Captured frames on disk: frame_0000.png, frame_0001.png, ... (8- or 16-bit grayscale PNG) by
// default; or the files a manifest's "frames" field names (PNG, BMP including 8-bit palette BMP
// read as grey levels, or any other one-channel format OpenCV reads). Every file is read with its
// size bounded by its header before it is read (io/bounded_read.hpp).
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

// What a frame must match: the calibrated camera size (checked against the file's header before
// the image is decoded). An empty size checks nothing.
struct FrameCheck {
    cv::Size camera;
    std::string calib; // the calibration file, named in the message
};

// Reads one PNG, checking the signature, the chunks, that it decodes, and that it is one-channel
// 8- or 16-bit. Throws fringe::Error naming the file and the problem.
cv::Mat read_gray_png(const std::string &path);
// Reads one frame of any format OpenCV decodes (PNG gets the chunk checks of read_gray_png; an
// 8-bit palette BMP with a grey palette reads as its grey levels), one channel, 8 or 16 bits.
cv::Mat read_gray_frame(const std::string &path, const FrameCheck &check = {});

// The name of frame i: frame_0000.png.
std::string frame_name(int index);

// The files of a capture: frame i is files[i] inside the frames folder (plain names); `ignored`
// are files of that folder known not to be frames. Empty `files`: frame_0000.png, ...
struct FrameFiles {
    std::vector<std::string> files;
    std::vector<std::string> ignored;
};

// Reads exactly `count` frames from `dir`; throws fringe::Error naming the file when one is
// missing, unreadable, of another size or bit depth than frame 0 or than the calibrated camera,
// or when the directory holds frames beyond the expected count (with named files: an image file
// that is neither a frame nor ignored).
FrameStack load_frames(const std::string &dir, int count);
FrameStack load_frames(const std::string &dir, int count, const FrameFiles &names,
                       const FrameCheck &check);
// Writes a stack as frame_NNNN.png (creates dir).
void write_frames(const std::string &dir, const std::vector<cv::Mat> &frames);

} // namespace fringe::io
