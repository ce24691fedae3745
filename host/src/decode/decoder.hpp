// Decoding captured frames into projector coordinates, per camera pixel, with a reason for every
// rejected pixel. Each method has a C++ reference here; the OpenCL kernels (host/src/ocl/) do the
// same per-pixel work and are tested against it.
#pragma once

#include "io/frames.hpp"
#include "patterns/pattern_set.hpp"

#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace fringe::decode {

// Why a pixel has no point. Stored per pixel in DecodeResult::reason (CV_8U).
enum Reason : std::uint8_t {
    kValid = 0,
    kShadow = 1,             // too dark: no projector light reaches the pixel
    kLowModulation = 2,      // fringe contrast below the threshold
    kSaturated = 3,          // a sample at full scale
    kUnwrapInconsistent = 4, // the levels / codes disagree about the fringe order
    kCodeAmbiguous = 5,      // undecidable Gray bits allow far-apart codes
    kOutsideProjector = 6,   // decoded coordinate outside the projector image
    kNoAnchor = 7,           // FTP: region without an absolute phase reference
    kTriangulation = 8,      // no point in front of both devices
    kDepthOutlier = 9,       // depth far from all its neighbours (mixed pixel at an edge)
    kMixedPixel = 10,        // modulation well below a neighbour's: the pixel straddles a shadow
                             // or depth edge, so its phase mixes two surfaces
    kReasonCount = 11
};
const char *reason_name(std::uint8_t r);

// Thresholds, as fractions of the sensor full scale unless stated.
struct DecodeParams {
    double shadow_level = 0.03;    // brightest sample (A + B, or white) below this: shadow
    double min_modulation = 0.015; // B of the finest level (or white - black) below this
    double unwrap_tolerance = 0.2; // max disagreement between levels, in cycles of the finer one
    double min_modulation_ratio = 0.85; // psp: B(finer) / B(coarser) below this x its typical
                                        // value over the image (the optics' contrast transfer
                                        // between the two periods): two surfaces mixed
    double ratio_floor = 0.3;           // the typical ratio is never taken below this
    // Gray bits: a bit is undecidable when |I - I_inv| (or 2 |I - T| without inverse patterns)
    // is below gray_significance standard deviations of its noise, the noise of a sample I (DN)
    // being read^2 + I x full / full_well (read noise as a fraction of full scale; shot noise
    // of full_well electrons at full scale; 0: none). See code_is_ambiguous().
    double gray_read_noise = 1.0 / 255; // 1 DN at 8 bits
    double gray_full_well = 20000;      // electrons at full scale
    double gray_significance = 3.0;     // standard deviations
    bool gray_subpixel = true;          // gray: sub-pixel stripe edges (gray_subpixel_edges)
    double ftp_band = 0.5;              // FTP band-pass radius, fraction of the carrier frequency
    double ftp_max_step = 1.2;          // FTP unwrapping: largest wrapped phase step between
                                        // neighbours that joins them (radians)
    double ftp_max_curvature = 0.3;     // FTP: wrapped second differences (x plus y) above this
                                        // reject the pixel (radians)
    int ftp_direction = 1;              // +1 when the projector column grows with the camera column
                                        // (decode() sets it from the calibration), else -1
    double edge_modulation_ratio = 0.5; // B below this x the largest B of the 3x3 neighbourhood:
                                        // mixed pixel
    double outlier_mm = 1.0;            // depth filter: see reject_depth_outliers()
                                        // (and neighbours exist) rejects the point
};

struct DecodeResult {
    cv::Mat proj_x, proj_y; // CV_32F projector coordinates, NaN where invalid (empty if the
                            // axis is not coded)
    cv::Mat phase;          // CV_32F wrapped phase of the finest level of the first axis
    cv::Mat modulation;     // CV_32F finest-level modulation B (DN)
    cv::Mat intensity;      // CV_32F mean brightness (DN)
    cv::Mat reason;         // CV_8U Reason
};

enum class Device { Auto, OpenCL, CpuRef };

// Decodes `frames` (already checked against the set's frame count). `device_used` receives
// "opencl: <device name>" or "cpu-ref" (and why, when Auto fell back).
DecodeResult decode(const patterns::PatternSet &set, const io::FrameStack &frames,
                    const DecodeParams &params, Device device, std::string *device_used = nullptr);

// ---- C++ reference of each stage (used by decode and by the kernel tests)
// -------------------------

// Temporal phase shifting, hierarchical unwrapping over the levels of one axis (coarse first).
// Writes coordinate (NaN invalid), finest modulation, wrapped finest phase, mean and reason.
// `ratio_min`: per level, the smallest accepted B(i) / B(i - 1) (min_modulation_ratio x
// typical_level_ratios).
void psp_reference(const patterns::PatternSet &set, patterns::Axis axis,
                   const io::FrameStack &frames, const DecodeParams &params,
                   const std::vector<float> &ratio_min, cv::Mat &coord, cv::Mat &modulation,
                   cv::Mat &phase, cv::Mat &mean, cv::Mat &reason);
// Typical B(level i) / B(level i - 1) of one axis (index 0: 0), the median over a sparse grid of
// well-lit pixels: the contrast the optics pass from one period to the next.
std::vector<float> typical_level_ratios(const patterns::PatternSet &set, patterns::Axis axis,
                                        const io::FrameStack &frames, const DecodeParams &params);
// Wrapped phase of one level: phase [0, 2pi), modulation B, background A, saturated flag.
void wrapped_phase_reference(const patterns::PhaseLevel &level, const io::FrameStack &frames,
                             cv::Mat &phase, cv::Mat &modulation, cv::Mat &background,
                             cv::Mat &saturated);
// Gray word (most significant bit first) to code index.
int gray_to_index(int gray);
// Whether the undecidable bits (a mask over the Gray word) leave the code ambiguous: more than
// `max_undecidable` (at most 2) undecidable bits, or readings that do not form one run of
// neighbouring codes (one bit: its two readings neighbours, i.e. the pixel is on that bit's
// stripe edge; two bits: four consecutive codes). An ambiguous pixel is rejected as
// kCodeAmbiguous. gray allows 2, gray-psp 1.
bool code_is_ambiguous(int gray, int undecidable, int max_undecidable = 2);
// Gray code of one block: code index (CV_32S, -1 invalid) and reason.
void gray_reference(const patterns::PatternSet &set, const patterns::GrayBlock &block,
                    const io::FrameStack &frames, const DecodeParams &params, cv::Mat &code,
                    cv::Mat &reason);
// Sub-pixel stripe edges of a Gray-only block (white and black frames required; else nothing
// changes). `code` as gray_reference writes it; `coord` (CV_32F, NaN where invalid) holds each
// valid pixel's stripe centre and is refined in place: along the coded direction of the camera
// image (rows or columns, whichever the code changes along more often), where two neighbouring
// pixels are one code apart, the flipping bit's signal (I - I_inv, or 2 (I - T)) changes sign;
// the zero crossing, interpolated linearly between the two pixels, is the camera position of the
// projector edge k unit - 0.5 (pixel centres at integers). Between two consecutive edges one
// code apart, every pixel of that code gets the projector coordinate interpolated linearly
// between the edges. A crossing whose step is not significant against the noise model
// (gray_significance) is not used. Run on the CPU after either device's gray decode.
void gray_subpixel_edges(const patterns::PatternSet &set, const patterns::GrayBlock &block,
                         const io::FrameStack &frames, const DecodeParams &params,
                         const cv::Mat &code, cv::Mat &coord);
// Heterodyne unwrapping of the three levels of one axis.
void heterodyne_reference(const patterns::PatternSet &set, patterns::Axis axis,
                          const io::FrameStack &frames, const DecodeParams &params, cv::Mat &coord,
                          cv::Mat &modulation, cv::Mat &phase, cv::Mat &mean, cv::Mat &reason);
// Gray-code-assisted (complementary) unwrapping of one axis.
void gray_psp_reference(const patterns::PatternSet &set, patterns::Axis axis,
                        const io::FrameStack &frames, const DecodeParams &params, cv::Mat &coord,
                        cv::Mat &modulation, cv::Mat &phase, cv::Mat &mean, cv::Mat &reason);
// Fourier-transform profilometry (Takeda) with quality-guided unwrapping and the marker anchor.
void ftp_decode(const patterns::PatternSet &set, const io::FrameStack &frames,
                const DecodeParams &params, cv::Mat &coord, cv::Mat &modulation, cv::Mat &phase,
                cv::Mat &mean, cv::Mat &reason);

// The last per-pixel pass of decode(): a valid pixel whose modulation is below `ratio` (> 0;
// 0 or less: no test) times the largest modulation of its 3x3 neighbourhood (the pixels inside
// the image) becomes kMixedPixel; then every pixel not valid gets NaN in each non-empty
// coordinate image. modulation and coordinates CV_32F, reason CV_8U, all of one size.
void mixed_pixels_reference(const cv::Mat &modulation, float ratio, cv::Mat &reason,
                            cv::Mat &proj_x, cv::Mat &proj_y);

// Rejects points further than params.outlier_mm from all of their valid 8-neighbours, or (with
// three or more valid neighbours) from all but one of them, so that isolated pairs go too; sets
// reason kDepthOutlier and NaN in `points` (CV_32FC3).
void reject_depth_outliers(cv::Mat &points, cv::Mat &reason, const DecodeParams &params);

} // namespace fringe::decode
