// Streaming accumulation of FSI frames into integer coefficient planes.
#include "fsi/accumulator.hpp"

#include "core/error.hpp"
#include "io/frames.hpp"

#include <cstdint>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace fringe::fsi {

Accumulator::Accumulator(const FsiSet &set)
    : set_(set), roles_(frame_roles(set)), seen_(static_cast<size_t>(set.total_frames()), false) {
    sp_.planes = set.planes();
}

void advise_huge_pages(void *p, size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    constexpr uintptr_t huge = uintptr_t(2) << 20;
    const uintptr_t a = (reinterpret_cast<uintptr_t>(p) + huge - 1) & ~(huge - 1);
    const uintptr_t e = (reinterpret_cast<uintptr_t>(p) + bytes) & ~(huge - 1);
    if (e > a)
        madvise(reinterpret_cast<void *>(a), e - a, MADV_HUGEPAGE);
#else
    (void)p;
    (void)bytes;
#endif
}

namespace {
template <typename Pix, typename Acc> void add_plane(const cv::Mat &f, Acc *plane, int sign) {
    const int W = f.cols;
    for (int y = 0; y < f.rows; ++y) {
        const Pix *s = f.ptr<Pix>(y);
        Acc *d = plane + static_cast<size_t>(y) * W;
        if (sign > 0)
            for (int x = 0; x < W; ++x)
                d[x] = static_cast<Acc>(d[x] + s[x]);
        else
            for (int x = 0; x < W; ++x)
                d[x] = static_cast<Acc>(d[x] - s[x]);
    }
}
} // namespace

void Accumulator::push(int idx, const cv::Mat &frame) {
    const std::string name = io::frame_name(idx < 0 ? 0 : idx);
    if (idx < 0 || idx >= set_.total_frames())
        throw Error("frame " + std::to_string(idx) + ": outside the pattern set (" +
                    std::to_string(set_.total_frames()) + " frames)");
    if (seen_[static_cast<size_t>(idx)])
        throw Error(name + ": given twice");
    if (frame.empty() || frame.channels() != 1 ||
        (frame.depth() != CV_8U && frame.depth() != CV_16U))
        throw Error(name + ": must be a one-channel 8- or 16-bit image");
    if (!started_) {
        sp_.size = frame.size();
        sp_.bits = frame.depth() == CV_8U ? 8 : 16;
        // Zero-filled here: ~40 000 page faults at 640x480 p = 16 with 4 KiB pages (~0.45 s on a
        // loaded 2-core VM), ~80 with transparent huge pages.
        const size_t n = static_cast<size_t>(sp_.planes) * sp_.pixels();
        if (sp_.bits == 8) {
            sp_.c16.reserve(n);
            advise_huge_pages(sp_.c16.data(), n * sizeof(int16_t));
            sp_.c16.assign(n, 0);
        } else {
            sp_.c32.reserve(n);
            advise_huge_pages(sp_.c32.data(), n * sizeof(int32_t));
            sp_.c32.assign(n, 0);
        }
        started_ = true;
    } else {
        if (frame.size() != sp_.size)
            throw Error(name + ": is " + std::to_string(frame.cols) + "x" +
                        std::to_string(frame.rows) + ", the first frame was " +
                        std::to_string(sp_.size.width) + "x" + std::to_string(sp_.size.height));
        if ((frame.depth() == CV_8U ? 8 : 16) != sp_.bits)
            throw Error(name + ": bit depth differs from the first frame (" +
                        std::to_string(sp_.bits) + " bit)");
    }
    seen_[static_cast<size_t>(idx)] = true;
    const FrameRole r = roles_[static_cast<size_t>(idx)];
    if (r.freq < 0) {
        const size_t ci = static_cast<size_t>(idx - set_.fsi_frames);
        auto &st = sp_.coarse;
        if (st.frames.size() <= ci)
            st.frames.resize(static_cast<size_t>(set_.total_frames() - set_.fsi_frames));
        st.frames[ci] = frame.clone();
        st.bits = sp_.bits;
        return;
    }
    const Frequency &f = set_.freqs[static_cast<size_t>(r.freq)];
    const int plane = (r.shift == 0 || r.shift == 2) ? f.plane_re : f.plane_im;
    const int sign = (r.shift == 0 || r.shift == 1) ? 1 : -1;
    const size_t off = static_cast<size_t>(plane) * sp_.pixels();
    if (sp_.bits == 8)
        add_plane<unsigned char>(frame, sp_.c16.data() + off, sign);
    else
        add_plane<unsigned short>(frame, sp_.c32.data() + off, sign);
}

std::vector<int> Accumulator::missing() const {
    std::vector<int> m;
    for (size_t i = 0; i < seen_.size(); ++i)
        if (!seen_[i])
            m.push_back(static_cast<int>(i));
    return m;
}

Spectra Accumulator::finish() {
    const std::vector<int> m = missing();
    if (!m.empty())
        throw Error(io::frame_name(m[0]) + ": missing (" + std::to_string(m.size()) + " of " +
                    std::to_string(set_.total_frames()) + " frames not given)");
    return std::move(sp_);
}

} // namespace fringe::fsi
