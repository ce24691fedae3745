// Streaming accumulation of FSI frames: each captured frame is added into (or subtracted from)
// its Fourier coefficient plane as it arrives, so no frame stack is ever held. The coarse psp
// frames of fsi-local (a few dozen) are kept as they are, for the psp decoder.
//
// Per camera pixel and frequency k:  D(k) = (I0 - I2) + j (I1 - I3) = 2 B H(k),
// H(k) = sum_x h(x) exp(-j 2 pi k.x / N) the forward DFT of the light transport h (README.md).
// Planes hold integers: int16 for 8-bit frames (|I0 - I2| <= 255), int32 for 16-bit frames.
#pragma once

#include "fsi/fsi_set.hpp"
#include "io/frames.hpp"

#include <opencv2/core.hpp>

#include <cstdint>
#include <vector>

namespace fringe::fsi {

// Accumulated coefficients of one scan. Plane p of pixel i is at data[p * pixels + i].
struct Spectra {
    cv::Size size;            // camera image size
    int bits = 8;             // frame bit depth
    int planes = 0;           // real coefficients per pixel (grid_w * grid_h)
    std::vector<int16_t> c16; // bits == 8
    std::vector<int32_t> c32; // bits == 16
    io::FrameStack coarse;    // fsi-local: the coarse psp frames (frame i = coarse frame i)
    size_t pixels() const { return static_cast<size_t>(size.area()); }
    // Coefficient of plane p at pixel i (as float).
    float at(int p, size_t i) const {
        const size_t k = static_cast<size_t>(p) * pixels() + i;
        return bits == 8 ? float(c16[k]) : float(c32[k]);
    }
    size_t bytes() const { return c16.size() * 2 + c32.size() * 4; }
};

// Advises the whole 2 MiB pages inside [p, p + bytes) as transparent huge pages (Linux; a no-op
// elsewhere or without THP): for large buffers about to be filled, whose page faults would
// otherwise dominate the fill.
void advise_huge_pages(void *p, size_t bytes);

class Accumulator {
  public:
    explicit Accumulator(const FsiSet &set);
    // Adds frame `frame_index` (index in the manifest's projection order). The first frame fixes
    // the camera size and bit depth. Throws fringe::Error (naming the frame) for an index outside
    // the set, a frame given twice, or a frame of another size, type or bit depth.
    void push(int frame_index, const cv::Mat &frame);
    // Frames still missing (in order).
    std::vector<int> missing() const;
    // Hands over the coefficients; throws fringe::Error naming the first missing frame.
    Spectra finish();

  private:
    const FsiSet &set_;
    std::vector<FrameRole> roles_;
    std::vector<bool> seen_;
    Spectra sp_;
    bool started_ = false;
};

} // namespace fringe::fsi
