// Decoding captured frames into projector coordinates, per camera pixel, with a reason for every
// rejected pixel. Each method has a C++ reference here; the OpenCL kernels (host/src/ocl/) do the
// same per-pixel work and are tested against it.
#pragma once

#include "decode/decode_shared.h"
#include "io/frames.hpp"
#include "patterns/pattern_set.hpp"

#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace fringe::decode {

// Why a pixel has no point. Stored per pixel in DecodeResult::reason (CV_8U).
// The values are decode_shared.h's (DC_R_*), which the OpenCL kernels use too.
enum Reason : std::uint8_t {
    kValid = DC_R_VALID,
    kShadow = DC_R_SHADOW,               // too dark: no projector light reaches the pixel
    kLowModulation = DC_R_LOWMOD,        // fringe contrast below the threshold
    kSaturated = DC_R_SATURATED,         // a sample at full scale
    kUnwrapInconsistent = DC_R_UNWRAP,   // the levels / codes disagree about the fringe order
    kCodeAmbiguous = DC_R_AMBIGUOUS,     // undecidable Gray bits allow far-apart codes
    kOutsideProjector = DC_R_OUTSIDE,    // decoded coordinate outside the projector image
    kNoAnchor = DC_R_NO_ANCHOR,          // FTP: region without an absolute phase reference
    kTriangulation = DC_R_TRIANGULATION, // no point in front of both devices
    kDepthOutlier = DC_R_DEPTH_OUTLIER,  // depth far from all its neighbours (mixed pixel at
                                         // an edge)
    kMixedPixel = DC_R_MIXED,            // fringe contrast B / A well below a neighbour's:
                                         // the pixel straddles a depth edge, so its phase
                                         // mixes two surfaces
    kRayGap = DC_R_RAYGAP,               // both axes coded: the decoded (column, row) lies
                                         // off the epipolar line of the pixel (the two codes
                                         // do not meet on its camera ray)
    kIsolated = DC_R_ISOLATED,           // no support: no valid 8-neighbour, or a speckle
                                         // region smaller than DecodeParams::speckle_size
                                         // whose depth joins nothing around
    kReasonCount = DC_R_COUNT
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
    double edge_contrast_ratio = 0.5;   // contrast B / A below this x the largest contrast of the
                                        // 3x3 neighbourhood: mixed pixel (mixed_pixels_reference)
    // Depth thresholds scale with the depth of one coordinate unit at each pixel:
    //   step_mm = |dz/dc| x unit, |dz/dc| from the triangulation (mm per projector pixel along
    //   the coded coordinate, or along the epipolar line with both axes), unit = one Gray code
    //   step (GrayBlock::unit) for gray; for the phase methods phase_noise_sigmas x the measured
    //   noise of the decoded coordinate (coordinate_noise), at least phase_unit x the finest
    //   period.
    double phase_unit = 1.0 / 256;   // phase methods: the smallest coordinate unit, fraction of the
                                     // finest period (a noiseless render measures no noise)
    double phase_noise_sigmas = 3.0; // phase methods: one coordinate unit in standard deviations
                                     // of the measured coordinate noise
    double outlier_steps = 2.0;      // depth filter: a point further than this x step_mm from
                                     // the plane of its neighbours is an outlier; a jump above
                                     // it separates neighbours (the speckle regions)
    int outlier_radius = 3;          // ... the neighbours: the (2r+1)^2 window around the point
    double outlier_support = 0.5;    // ... and at least this fraction of them must lie on that
                                     // plane (a surface, not a scatter of wrong points)
    int speckle_size = 20;           // regions of fewer valid pixels, joined to nothing around
                                     // them, are rejected (kIsolated); lone points always are
    int speckle_radius = 4;          // ... "around them": within this many pixels
    double ray_gap_units = 2.0;      // both axes: a point further than this x unit (projector
                                     // pixels) from its epipolar line is rejected (kRayGap)
    double ray_gap_fit_units = 1.0;  // both axes: a median gap above this x unit (and 0.5 px)
                                     // means the calibration does not fit the frames: the
                                     // decode fails
    double min_axis_disparity = 0.1; // one axis coded: refuse when the coordinate carries less
                                     // than this fraction of the disparity (cosine of its angle
                                     // to the epipolar line at the image centre)
    double warn_axis_disparity = 0.5; // ... and warn below this fraction
};

// One coordinate unit of the set, projector pixels: the Gray step (the largest block unit) for
// gray; phase_unit x the finest period (or the FTP carrier period) for the phase methods (the
// floor: reconstruct() raises it to phase_noise_sigmas x coordinate_noise()).
double coordinate_unit(const patterns::PatternSet &set, const DecodeParams &params);
// The noise of a decoded coordinate (projector pixels, one standard deviation), measured on the
// scan itself: the median absolute second difference along camera rows (proj_x) or columns
// (proj_y) over the pixels where `valid` (CV_8U, or empty: where the coordinate is finite),
// scaled to a standard deviation (1.4826 / sqrt(6): a smooth surface's slope cancels, its
// curvature is negligible over three pixels, depth edges are outvoted). NaN below 100 samples.
double coordinate_noise(const cv::Mat &proj_x, const cv::Mat &proj_y, const cv::Mat &valid);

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

// The last per-pixel pass of decode(), on the fringe contrast c = B / A' (A' = max(A, a_floor),
// a_floor > 0 keeps unlit pixels from dividing by nothing). A valid pixel becomes kMixedPixel
//  - when its contrast is below `ratio` times that of a pixel of its 3x3 neighbourhood (the
//    pixels inside the image): it blends the phases of two surfaces, which lowers B but not A;
//  - or when a neighbour's contrast is below `ratio` times its own (that neighbour lies in a
//    projector shadow) while its B is below `ratio` times the largest B of the neighbourhood:
//    part of the pixel is in shadow, so its phase is that of the lit part only.
// The albedo cancels in B / A and a printed edge has lit pixels on both sides, so neither rule
// fires there. Contrasts are compared as products (B A'_n < ratio A' B_n), no division.
// `ratio` 0 or less: no test. Then every pixel not valid gets NaN in each non-empty coordinate
// image. modulation, mean and coordinates CV_32F, reason CV_8U, all of one size.
void mixed_pixels_reference(const cv::Mat &modulation, const cv::Mat &mean, float ratio,
                            float a_floor, cv::Mat &reason, cv::Mat &proj_x, cv::Mat &proj_y);

// Rejects points that do not lie on the surface of their neighbours: the plane fitted (least
// squares, twice refitted to the neighbours within the limit of it) to the valid points of the
// (2 radius + 1)^2 window around the point, without the point. The point goes (kDepthOutlier,
// NaN in `points`, CV_32FC3) when its depth is further than its `limit_mm` (CV_32F per pixel)
// from that plane, or when fewer than `support` of its neighbours lie within the limit of the
// plane (no surface there, a scatter of wrong points supporting each other). Points with fewer
// than 6 valid neighbours are left to reject_isolated(). Returns the number rejected.
size_t reject_depth_outliers(cv::Mat &points, cv::Mat &reason, const cv::Mat &limit_mm,
                             int radius = 3, double support = 0.5);
// The quick depth test, for dense decoders that need no surface fit (FSI): rejects points whose
// depth jumps by more than `limit_mm` (CV_32F per pixel, the centre pixel's) to all of their
// valid 8-neighbours, or (with three or more valid neighbours) to all but one of them, so that
// isolated pairs go too; sets kDepthOutlier and NaN in `points` (CV_32FC3).
void reject_depth_jumps(cv::Mat &points, cv::Mat &reason, const cv::Mat &limit_mm);
// The mixed-pixel test of the triangulated points: a valid point at a depth edge (a valid
// 8-neighbour more than `limit_mm`, the point's own, CV_32F per pixel, away in depth) whose
// modulation B is below `ratio` times the largest B of its 3x3 neighbourhood becomes
// kMixedPixel (NaN in `points`): it blends a bright and a dim surface, and the bright one
// dominates its phase while its contrast stays (mixed_pixels_reference cannot see it). A
// printed edge on one surface has no depth edge, so it stays. Returns the number rejected.
size_t reject_mixed_depth_edges(cv::Mat &points, const cv::Mat &modulation, cv::Mat &reason,
                                const cv::Mat &limit_mm, float ratio);
// Rejects points without support (kIsolated, NaN in `points`). Regions: valid points connected
// through 8-neighbours whose depths differ by at most the larger of their two `limit_mm` values.
// A region smaller than `speckle_size` pixels goes unless one of its points joins a point of a
// larger region within `radius` pixels (Chebyshev distance d, depth within its limit x d): the
// surrounding surface, across a gap of rejected pixels. A lone point (no valid 8-neighbour)
// always goes. Returns the number rejected.
size_t reject_isolated(cv::Mat &points, cv::Mat &reason, const cv::Mat &limit_mm, int speckle_size,
                       int radius);

} // namespace fringe::decode
