// Decoding FSI coefficients: per camera pixel, the inverse DFT of its spectrum gives its light
// transport h over the projector grid (fsi-local: folded into p x p and unfolded with the coarse
// psp coordinate); the direct spot is the maximum of h within `epipolar_band` of the epipolar
// line, located to subpixel by the chosen estimator. The per-pixel work runs in OpenCL
// (fsi.cl) with this file's C++ reference beside it; tests bound their difference.
#pragma once

#include "core/timer.hpp"
#include "decode/decoder.hpp"
#include "fsi/accumulator.hpp"
#include "fsi/fsi_set.hpp"
#include "geometry/calibration.hpp"

#include <opencv2/core.hpp>

#include <functional>
#include <string>
#include <vector>

namespace fringe::fsi {

// Subpixel estimators of the direct spot (README.md compares them on the translucent sphere).
enum class Estimator {
    Centroid,      // grayscale centroid of the (2r+1)^2 window (the FSI paper's), no floor removal
    FloorCentroid, // centroid of the window after subtracting the local floor (mean of the ring
                   // just outside the window), negative weights clipped
    Parabolic      // 1D three-point parabola per axis through the peak and its neighbours
};
const char *estimator_name(Estimator e);
// Throws fringe::Error for an unknown name.
Estimator parse_estimator(const std::string &name);

struct FsiParams {
    double epipolar_band = 2.0; // d: the peak is searched within d projector px of the epipolar
                                // line (the rig is calibrated; 2 px covers calibration error)
    int window = 2;             // r: the spot window is (2r+1)^2 cells, the floor ring r+1
    Estimator estimator = Estimator::Parabolic; // the least biased on the translucent sphere
    double shadow_level = 0.03; // total transported light (white - black) below this fraction
                                // of full scale: shadow
    double min_peak = 0.004;    // direct peak above the floor below this fraction of full
                                // scale: too weak to locate
    double outlier_mm = 1.0;    // depth filters (decode::reject_depth_jumps, then
                                // reject_isolated with coarse.speckle_size); 0: off
    decode::DecodeParams coarse = coarse_defaults(); // thresholds of the coarse psp decode
    // The coarse set only picks the p x p tile, so its mixed-pixel test (finer level's
    // modulation much below the coarser one's) is off: under subsurface scattering the fine
    // fringes lose most of their contrast and that test would reject every translucent pixel.
    static decode::DecodeParams coarse_defaults() {
        decode::DecodeParams d;
        d.min_modulation_ratio = 0.0;
        return d;
    }
};

// Per camera pixel results (camera resolution).
struct FsiResult {
    cv::Mat proj_x, proj_y;     // CV_32F projector coordinates of the direct spot, NaN invalid
    cv::Mat coarse_x, coarse_y; // CV_32F coarse psp coordinates (fsi-local; empty for fsi)
    cv::Mat direct;             // CV_32F direct component: spot window sum above the floor (DN)
    cv::Mat global;             // CV_32F global component: total transported light - direct (DN)
    cv::Mat peak;               // CV_32F peak transport value above the floor (DN per cell)
    cv::Mat ratio;              // CV_32F peak-to-global ratio: peak / global (quality map)
    cv::Mat reason;             // CV_8U decode::Reason
    cv::Mat points;             // CV_32FC3 camera-frame points (mm), NaN invalid
    std::string device;         // "opencl: <device>" or "cpu-ref" (and why)
    core::StageTimes times;
};

// Result of locating the spot in one pixel's transport.
struct Spot {
    bool found = false;
    float u = 0, v = 0; // unfolded grid cell coordinates (subpixel) of the direct spot
    float peak = 0;     // h at the peak minus the floor
    float floor = 0;    // mean h on the ring around the window
    float direct = 0;   // window sum above the floor
    float total = 0;    // sum of h over the grid (= H(0))
};

// Geometry of a decode: per camera pixel epipolar line and (fsi-local) coarse cell.
struct PixelGeometry {
    cv::Mat line;   // CV_32FC4 (a, b, c, ok): distance of a candidate at q is |a qx + b qy + c|
    cv::Mat coarse; // CV_32FC2 coarse unfolded cell (fsi-local), NaN when invalid
    cv::Mat cells;  // fsi: CV_32FC2 grid_h x grid_w, the coordinates q of each cell's centre in
                    // the line's frame (undistorted projector px); empty for fsi-local (q is the
                    // projector pixel of the cell centre)
};

// Full complex spectrum (grid_h x grid_w, CV_64FC2) of pixel i, H(k) = D(k) / (2B), with the
// conjugate half filled in.
cv::Mat pixel_spectrum(const FsiSet &set, const Spectra &sp, size_t pixel);
// Inverse 2D DFT of a complex spectrum, straightforward O(N^2) sums in double:
//   h(x, y) = 1/(W H) sum_k H(k) exp(+j 2 pi (kx x / W + ky y / H)). Returns the real part
// (CV_64F); `imag_max` receives the largest |imaginary part| (0 for a Hermitian spectrum).
cv::Mat inverse_dft(const cv::Mat &spectrum, double *imag_max = nullptr);
// Light transport of camera pixel (x, y): grid_h x grid_w CV_64F (fsi-local: folded p x p), in DN
// per grid cell under full-white light.
cv::Mat transport_reference(const FsiSet &set, const Spectra &sp, cv::Point pixel);

// Peak search in the epipolar band and subpixel location (the C++ reference of the kernel's
// second half). `h` is grid_h x grid_w (any float type converted to float), `line` the pixel's
// (a, b, c), `coarse_cell` its coarse cell (fsi-local) or NaN.
Spot locate_spot(const FsiSet &set, const cv::Mat &h, const cv::Vec4f &line, cv::Vec2f coarse_cell,
                 const cv::Mat &cells, const FsiParams &params);

// Coarse decode (fsi-local) and the per-pixel epipolar lines.
PixelGeometry pixel_geometry(const FsiSet &set, const Spectra &sp,
                             const geometry::Calibration &calib, const FsiParams &params,
                             cv::Mat *coarse_x = nullptr, cv::Mat *coarse_y = nullptr,
                             cv::Mat *coarse_reason = nullptr);

// Progress callback: (stage name, done, total).
using Progress = std::function<void(const char *, long, long)>;

// Decodes a scan. Device::Auto uses OpenCL when available (falls back to the reference, saying
// why in `device`). Throws fringe::Error when the spectra do not fit the set or calibration.
FsiResult decode(const FsiSet &set, const Spectra &sp, const geometry::Calibration &calib,
                 const FsiParams &params, decode::Device device,
                 const Progress &progress = nullptr);

// The OpenCL half: transform + search for every pixel. Returns false (and why) when OpenCL is
// unusable for this set; throws fringe::Error on an OpenCL failure mid-run.
bool transform_opencl(const FsiSet &set, const Spectra &sp, const PixelGeometry &geo,
                      const FsiParams &params, std::vector<Spot> &spots, std::string *device,
                      const Progress &progress = nullptr);
// Starts the OpenCL runtime and builds the kernel for `set` and `bits`-bit frames ahead of
// transform_opencl (which would otherwise do it first); thread-safe, does nothing when OpenCL is
// unusable.
void prepare_opencl(const FsiSet &set, int bits);
// The C++ reference of the same.
void transform_reference(const FsiSet &set, const Spectra &sp, const PixelGeometry &geo,
                         const FsiParams &params, std::vector<Spot> &spots,
                         const Progress &progress = nullptr);

} // namespace fringe::fsi
