// The decode stages on an OpenCL device: same inputs, outputs and reasons as the C++ references
// of decode/decoder.hpp (psp_reference, heterodyne_reference, gray_reference,
// gray_psp_reference). The kernels are decode/decode.cl, built by the process's ocl::Runtime.
// Throws fringe::Error on an OpenCL failure.
#pragma once

#include "decode/decoder.hpp"
#include "ocl/runtime.hpp"

#include <memory>

namespace fringe::ocl {

// `aux` false skips the phase and mean outputs (they stay empty). `specialise`: use the kernel
// built for this layout (all levels linear) rather than the generic one.
void psp(Runtime &rt, const patterns::PatternSet &set, patterns::Axis axis,
         const io::FrameStack &frames, const decode::DecodeParams &p,
         const std::vector<float> &ratio_min, cv::Mat &coord, cv::Mat &modulation, cv::Mat &phase,
         cv::Mat &mean, cv::Mat &reason, bool aux = true, bool specialise = true);
// psp() in its steps: the constructor uploads the tables, (re)allocates the outputs and picks the
// kernel; run() enqueues the kernel alone and waits for it (any number of times: benchmarks);
// sync() makes the outputs visible in the images. The frames and images must outlive the job.
class PspJob {
  public:
    PspJob(Runtime &rt, const patterns::PatternSet &set, patterns::Axis axis,
           const io::FrameStack &frames, const decode::DecodeParams &p,
           const std::vector<float> &ratio_min, cv::Mat &coord, cv::Mat &modulation, cv::Mat &phase,
           cv::Mat &mean, cv::Mat &reason, bool aux = true, bool specialise = true);
    ~PspJob();
    PspJob(const PspJob &) = delete;
    PspJob &operator=(const PspJob &) = delete;
    void run();
    void sync();

  private:
    struct Impl;
    std::unique_ptr<Impl> d_;
};
void heterodyne(Runtime &rt, const patterns::PatternSet &set, patterns::Axis axis,
                const io::FrameStack &frames, const decode::DecodeParams &p, cv::Mat &coord,
                cv::Mat &modulation, cv::Mat &phase, cv::Mat &mean, cv::Mat &reason);
void gray(Runtime &rt, const patterns::PatternSet &set, const patterns::GrayBlock &block,
          const io::FrameStack &frames, const decode::DecodeParams &p, cv::Mat &code,
          cv::Mat &reason);
void gray_psp(Runtime &rt, const patterns::PatternSet &set, patterns::Axis axis,
              const io::FrameStack &frames, const decode::DecodeParams &p, cv::Mat &coord,
              cv::Mat &modulation, cv::Mat &phase, cv::Mat &mean, cv::Mat &reason);

// decode::mixed_pixels_reference on the device: the same arguments and results (continuous
// images; empty coordinate images are left alone).
void mixed_pixels(Runtime &rt, const cv::Mat &modulation, const cv::Mat &mean, float ratio,
                  float a_floor, cv::Mat &reason, cv::Mat &proj_x, cv::Mat &proj_y);

// The process's runtime with the decode program built, or nullptr when there is no usable
// OpenCL device or the program does not build there (then `why` receives the reason).
Runtime *decode_runtime(std::string *why = nullptr);
// "built" or "cache": how the runtime got the decode program (building it now if needed).
std::string program_origin(Runtime &rt);

} // namespace fringe::ocl
