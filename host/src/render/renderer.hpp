// The virtual scanner: renders the camera frames of a Scene lit by projector patterns, for a
// calibrated camera-projector rig (geometry::Calibration), with the ground truth of every pixel.
//
// Model (details and units in host/src/render/README.md):
//   Each camera pixel is integrated over n x n subsamples. A subsample's ray (camera intrinsics
//   with distortion) hits the nearest surface at X; X is projected into the projector (with
//   projector distortion) to a projector coordinate p; X is lit when it is in front of the
//   projector, faces it and nothing lies between X and the projector centre. The pixel value is
//     DN = full_scale * gain * exposure * mean over subsamples of
//          albedo(X) * (cos(theta_p) * falloff(X) * E(p) + ambient)
//   with E = the pattern after projector gamma (v -> v^gamma) and projector defocus, sampled
//   bilinearly at p (pixel centres at integers; zero outside the projector image). Then camera
//   defocus (Gaussian blur), read noise and optional shot noise, quantisation with saturation.
//   Everything but E is precomputed once per scene, so each pattern renders fast.
#pragma once

#include "geometry/calibration.hpp"
#include "render/scene.hpp"

#include <opencv2/core.hpp>

#include <cstdint>
#include <vector>

namespace fringe::render {

struct RenderOptions {
    int supersample = 3;          // n x n stratified subsamples per camera pixel (1..16)
    double projector_gamma = 1.0; // emitted = v^gamma for pattern value v in [0, 1]
    double ambient = 0.02;        // ambient irradiance, in units of the full-white projector
                                  // irradiance at normal incidence (>= 0)
    double gain = 0.85;           // fraction of full scale for albedo 1 lit head-on by white
    double exposure = 1.0;        // multiplies gain (exposure time relative to nominal)
    bool inverse_square = false;  // irradiance falls off as (reference_distance / d)^2
    double reference_distance_mm = 300.0; // projector distance d where falloff is 1
    double projector_defocus = 0.0;       // Gaussian sigma of the pattern blur, projector pixels
    double camera_defocus = 0.0;          // Gaussian sigma of the image blur, camera pixels
    double noise_sigma = 1.0;             // Gaussian read noise, DN of the output bit depth
    double electrons_per_dn = 0.0;        // shot noise: Poisson-like variance DN / electrons_per_dn
                                          // (0: no shot noise)
    int bits = 8;                         // 8 (CV_8U) or 16 (CV_16U)
    std::uint64_t seed = 1; // noise seed; frame i uses a stream derived from (seed, i)
    bool shadows = true;    // projector shadow test
    // Translucent materials: depth slices of the subsurface tail and the lateral blur growth.
    int subsurface_slices = 6;         // slices integrated along the camera ray below the surface
    double subsurface_max_depth = 4.0; // deepest slice, in mean free paths
    double subsurface_spread = 1.0;    // lateral blur sigma (mm) per mm of depth
};

// Throws fringe::Error naming the option when a value is out of range.
void validate_options(const RenderOptions &opt);

// A Gaussian blur of `image` (CV_32F, zero outside) by `sigma` px, held on a grid of step `step`
// (a power of two dividing both sizes): pixel j averages source pixels [j step, (j + 1) step), so
// it sits at source coordinate j step + (step - 1) / 2. `step` 1 is the plain full-resolution
// blur. Wide levels of the subsurface tail use it (step <= sigma / 2.5).
cv::Mat blur_on_grid(const cv::Mat &image, double sigma, int step);
// Bilinear sample of a blur_on_grid() result at source coordinate (x, y); the point must lie at
// least one grid step inside the image.
float sample_on_grid(const cv::Mat &grid, int step, float x, float y);

// Per camera pixel ground truth, at the pixel centre (one ray through the pixel centre).
struct GroundTruth {
    cv::Mat depth;     // CV_32F: z of the hit in the camera frame (mm); NaN where nothing is hit
    cv::Mat points;    // CV_32FC3: hit point in the camera frame (mm); NaN where nothing is hit
    cv::Mat normal;    // CV_32FC3: unit surface normal facing the camera; NaN where nothing
    cv::Mat object_id; // CV_32S: id of the object hit; -1 where nothing is hit
    cv::Mat projector; // CV_32FC2: projector coordinate (x, y) of the hit (distorted pixels);
                       // NaN where nothing is hit or the hit is behind the projector
    cv::Mat lit;       // CV_8U: 255 where the hit is lit (in front of the projector, inside its
                       // image, facing it, not in shadow), else 0
    cv::Mat uniform;   // CV_8U: 255 where every subsample of the pixel hits the same object and
                       // is lit, i.e. the pixel is away from edges and shadow borders
};

class Renderer {
  public:
    // Precomputes the geometry (ray casting, projector coordinates, shading) for every
    // subsample. Throws fringe::Error for an invalid calibration, options or scene.
    Renderer(Scene scene, const geometry::Calibration &calib, const RenderOptions &opt = {});

    // Noiseless sensor signal in DN of the output bit depth (CV_32F, camera resolution), before
    // camera defocus, noise and quantisation. `pattern`: projector resolution, one channel,
    // CV_8U (v / 255), CV_16U (v / 65535) or CV_32F (v in [0, 1]). Throws fringe::Error when the
    // pattern has the wrong size or type.
    cv::Mat render_linear(const cv::Mat &pattern) const;
    // A captured frame (CV_8U or CV_16U): render_linear + camera defocus + noise + quantisation.
    // Deterministic for a given (options.seed, frame_index).
    cv::Mat render(const cv::Mat &pattern, int frame_index = 0) const;
    // Frame under uniform projector light of value v in [0, 1] (e.g. 1: a white frame).
    cv::Mat render_uniform(double v, int frame_index = 0) const;

    const GroundTruth &truth() const { return truth_; }
    const Scene &scene() const { return scene_; }
    const geometry::Calibration &calibration() const { return calib_; }
    const RenderOptions &options() const { return opt_; }
    double full_scale() const { return opt_.bits == 16 ? 65535.0 : 255.0; }

    // One light path into a camera pixel: irradiance weight (DN per unit emitted pattern value,
    // already divided by the subsample count), projector coordinate, and the blur level of the
    // pattern it samples (0: projector defocus only; k > 0: blur_sigmas()[k]).
    struct Tap {
        float px, py;
        float weight;
        int level;
    };
    // Projector-space blur sigma of each level (level 0 = options.projector_defocus).
    const std::vector<double> &blur_sigmas() const { return blur_sigmas_; }

  private:
    void precompute();
    // The emitted pattern (gamma applied, zero border of pad_) blurred to every used level; a
    // wide level is held at 1 / level_step_[l] of the resolution (see precompute()).
    // The images are per-thread buffers, valid until this thread's next call.
    const std::vector<cv::Mat> &emitted_levels(const cv::Mat &pattern) const;

    Scene scene_;
    geometry::Calibration calib_;
    RenderOptions opt_;
    GroundTruth truth_;
    std::vector<double> blur_sigmas_;
    // Compressed rows of taps: pixel i owns taps_[offsets_[i] .. offsets_[i + 1]).
    std::vector<Tap> taps_;
    std::vector<std::uint32_t> offsets_;
    cv::Mat ambient_; // CV_32F: ambient term per camera pixel (DN)
    std::vector<bool> level_used_;
    std::vector<int> level_step_; // sampling step of each level's image (1, 2, 4, ... px)
    int pad_ = 1; // zero border of the emitted-pattern images (covers the widest blur)
    int padded_w_ = 0, padded_h_ = 0; // emitted image size with the border (multiples of the steps)
};

// ---- Rigs and the standard scene of the accuracy tests
// -------------------------------------------

// A camera-projector rig: projector `baseline_mm` to the +x side of the camera, turned (about the
// camera y axis) so its optical axis crosses the camera axis at `converge_mm`. Principal points at
// the image centres ((w - 1) / 2, (h - 1) / 2).
struct RigSpec {
    cv::Size camera{640, 480};
    double camera_f = 1800.0;                                          // px
    cv::Vec<double, 5> camera_dist{-0.05, 0.02, 0.0005, -0.0003, 0.0}; // k1 k2 p1 p2 k3
    cv::Size projector{1280, 720};
    double projector_f = 2000.0; // px
    cv::Vec<double, 5> projector_dist{0.03, -0.01, 0.0, 0.0, 0.0};
    double baseline_mm = 80.0;
    double converge_mm = 300.0;
};
geometry::Calibration make_rig(const RigSpec &spec);
// The standard rig: make_rig(RigSpec{}) (camera 640x480 f 1800, projector 1280x720 f 2000,
// 80 mm baseline, converging at 300 mm).
geometry::Calibration standard_rig();

// The standard scene: an opaque sphere of 25.4 mm diameter (id 2, albedo 0.8) centred 300 mm away
// on the camera axis, in front of an infinite plane z = 330 mm (id 1, albedo 0.6).
constexpr double kStandardSphereRadius = 12.7;
constexpr double kStandardSphereZ = 300.0;
constexpr double kStandardPlaneZ = 330.0;
constexpr int kStandardPlaneId = 1;
constexpr int kStandardSphereId = 2;
Scene sphere_on_plane();
// Options of the standard scene: defaults (3x3 supersampling, noise sigma 1 DN, 8 bit).
RenderOptions standard_options();

} // namespace fringe::render
