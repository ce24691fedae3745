// The virtual scanner's renderer: per-subsample geometry precomputed once, patterns rendered as
// weighted bilinear taps into (blurred) emitted-pattern images.
#include "render/renderer.hpp"

#include "core/error.hpp"

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

namespace fringe::render {

namespace {

// Sigma, in steps of the coarse grid, of the Gaussian that completes a blur of `sigma` px after
// step x step box averaging (variance (step^2 - 1) / 12 per axis).
double grid_sigma(double sigma, int step) {
    const double rest2 = sigma * sigma - (double(step) * step - 1) / 12.0;
    return rest2 > 0 ? std::sqrt(rest2) / step : 0.0;
}

// reduced[k] = 2^k x 2^k box averages of `image` for 2^k <= max_step (reduced[0] shares
// `image`); the vector's images are reused when their sizes fit.
void box_pyramid(const cv::Mat &image, int max_step, std::vector<cv::Mat> &reduced) {
    reduced.resize(1);
    reduced[0] = image;
    for (size_t k = 1; (1 << k) <= max_step; ++k) {
        reduced.resize(k + 1);
        cv::resize(reduced[k - 1], reduced[k],
                   cv::Size(reduced[k - 1].cols / 2, reduced[k - 1].rows / 2), 0, 0,
                   cv::INTER_AREA); // exact 2 x 2 averages
    }
}

// `out` = the blur by `sigma` px on the grid of `step` (a power of two within the pyramid); it
// shares the pyramid's image where no blur is left to add (read-only then).
void blur_level(const std::vector<cv::Mat> &reduced, double sigma, int step, cv::Mat &out) {
    size_t k = 0;
    while ((1 << k) < step)
        ++k;
    for (const cv::Mat &r : reduced) // an `out` that shared a pyramid image gets its own
        if (!out.empty() && out.datastart == r.datastart)
            out.release();
    const double s = grid_sigma(sigma, step);
    if (s > 0)
        cv::GaussianBlur(reduced[k], out, cv::Size(0, 0), s, s, cv::BORDER_CONSTANT);
    else
        out = reduced[k];
}

constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();

// What one ray sees: the surface, its projector coordinate and how it is lit.
struct Sample {
    bool hit = false;
    int object = -1;
    cv::Vec3d X, n, dir; // point, normal facing the camera, camera ray direction (unit)
    double albedo = 0;
    bool in_front = false; // in front of the projector (z_p > 0)
    cv::Point2d p;         // projector coordinate (distorted pixels)
    bool lit = false;      // inside the projector image, facing it, not shadowed
    double irradiance = 0; // cos(theta_p) * falloff (0 when not lit)
};

// Un-normalised tap before blur levels are chosen: sigma is the tail blur (projector px).
struct RawTap {
    float px, py, weight, sigma;
};

std::uint64_t splitmix64(std::uint64_t x) {
    x += 0x9e3779b97f4a7c15ULL;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
    return x ^ (x >> 31);
}

// Subsample positions in [0, 1)^2 for one pixel: multi-jittered (Chiu, Shirley and Wang) and
// point-symmetric about the pixel centre. Multi-jittered: one sample per cell of an n x n grid
// and one per row and per column of the n^2 x n^2 fine grid, shuffled per pixel, so edges at
// any angle (nearly axis-aligned ones included) integrate without the coherent staircase error
// of a regular grid. Point-symmetric: samples come in pairs p, 1 - p (plus the centre for odd
// n), so the sample centroid is the pixel centre and a signal linear over the pixel integrates
// exactly, as on a real sensor. Deterministic per pixel.
void subsample_offsets(int n, std::uint64_t pixel, std::vector<cv::Point2d> &p) {
    p.resize(static_cast<size_t>(n * n));
    if (n == 1) {
        p[0] = {0.5, 0.5};
        return;
    }
    std::uint64_t state = splitmix64(pixel ^ 0xa0761d6478bd642fULL);
    auto uniform = [&]() {
        state = splitmix64(state);
        return double(state >> 11) * (1.0 / 9007199254740992.0);
    };
    // sub[i][j]: fine-grid sub-index of cell (i, j) along one axis; jit[i][j]: jitter in [0, 1).
    // Along x the sub-indices of column i over j are a permutation; the symmetry asks
    // sub[n-1-i][n-1-j] = n-1-sub[i][j] and jit[n-1-i][n-1-j] = 1 - jit[i][j].
    auto axis = [&](std::vector<int> &sub, std::vector<double> &jit) {
        sub.assign(static_cast<size_t>(n * n), 0);
        jit.assign(static_cast<size_t>(n * n), 0.5);
        auto idx = [&](int i, int j) { return static_cast<size_t>(i * n + j); };
        for (int i = 0; i <= (n - 1) / 2; ++i) {
            const int mi = n - 1 - i;
            if (i < mi) {
                std::vector<int> perm(static_cast<size_t>(n));
                for (int k = 0; k < n; ++k)
                    perm[static_cast<size_t>(k)] = k;
                for (int k = n - 1; k > 0; --k)
                    std::swap(perm[static_cast<size_t>(k)],
                              perm[static_cast<size_t>(std::min(int(uniform() * (k + 1)), k))]);
                for (int j = 0; j < n; ++j) {
                    const double r = uniform();
                    sub[idx(i, j)] = perm[static_cast<size_t>(j)];
                    jit[idx(i, j)] = r;
                    sub[idx(mi, n - 1 - j)] = n - 1 - perm[static_cast<size_t>(j)];
                    jit[idx(mi, n - 1 - j)] = 1 - r;
                }
            } else {
                // Middle column (odd n): pairs of values (v, n-1-v) over rows (j, n-1-j).
                std::vector<int> vals;
                for (int v = 0; v < i; ++v)
                    vals.push_back(v);
                for (int k = int(vals.size()) - 1; k > 0; --k)
                    std::swap(vals[static_cast<size_t>(k)],
                              vals[static_cast<size_t>(std::min(int(uniform() * (k + 1)), k))]);
                for (int j = 0; j < i; ++j) {
                    int v = vals[static_cast<size_t>(j)];
                    if (uniform() < 0.5)
                        v = n - 1 - v;
                    const double r = uniform();
                    sub[idx(i, j)] = v;
                    jit[idx(i, j)] = r;
                    sub[idx(i, n - 1 - j)] = n - 1 - v;
                    jit[idx(i, n - 1 - j)] = 1 - r;
                }
                sub[idx(i, i)] = i;
                jit[idx(i, i)] = 0.5;
            }
        }
    };
    std::vector<int> sx, sy;
    std::vector<double> jx, jy;
    axis(sx, jx); // indexed [column i][row j]
    axis(sy, jy); // indexed [row j][column i]
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
            const size_t a = static_cast<size_t>(i * n + j), b = static_cast<size_t>(j * n + i);
            p[static_cast<size_t>(j * n + i)] = {(i + (sx[a] + jx[a]) / n) / n,
                                                 (j + (sy[b] + jy[b]) / n) / n};
        }
}

bool inside_projector(const geometry::Intrinsics &P, cv::Point2d p) {
    return p.x >= -0.5 && p.y >= -0.5 && p.x <= P.width - 0.5 && p.y <= P.height - 0.5;
}

void opt_check(bool ok, const char *name, const std::string &what) {
    if (!ok)
        throw Error(std::string("render option ") + name + ": " + what);
}

} // namespace

void validate_options(const RenderOptions &o) {
    auto fin = [](double v) { return std::isfinite(v); };
    opt_check(o.supersample >= 1 && o.supersample <= 16, "supersample", "must be in 1..16");
    opt_check(fin(o.projector_gamma) && o.projector_gamma > 0 && o.projector_gamma <= 10,
              "projector_gamma", "must be in (0, 10]");
    opt_check(fin(o.ambient) && o.ambient >= 0 && o.ambient <= 100, "ambient",
              "must be in [0, 100]");
    opt_check(fin(o.gain) && o.gain > 0 && o.gain <= 1000, "gain", "must be in (0, 1000]");
    opt_check(fin(o.exposure) && o.exposure > 0 && o.exposure <= 1000, "exposure",
              "must be in (0, 1000]");
    opt_check(fin(o.reference_distance_mm) && o.reference_distance_mm > 0, "reference_distance_mm",
              "must be positive");
    opt_check(fin(o.projector_defocus) && o.projector_defocus >= 0 && o.projector_defocus <= 100,
              "projector_defocus", "sigma must be in [0, 100] projector pixels");
    opt_check(fin(o.camera_defocus) && o.camera_defocus >= 0 && o.camera_defocus <= 100,
              "camera_defocus", "sigma must be in [0, 100] camera pixels");
    opt_check(fin(o.noise_sigma) && o.noise_sigma >= 0 && o.noise_sigma <= 1e4, "noise_sigma",
              "must be in [0, 10000] DN");
    opt_check(fin(o.electrons_per_dn) && o.electrons_per_dn >= 0, "electrons_per_dn",
              "must not be negative");
    opt_check(o.bits == 8 || o.bits == 16, "bits", "must be 8 or 16");
    opt_check(o.subsurface_slices >= 1 && o.subsurface_slices <= 64, "subsurface_slices",
              "must be in 1..64");
    opt_check(fin(o.subsurface_max_depth) && o.subsurface_max_depth > 0 &&
                  o.subsurface_max_depth <= 50,
              "subsurface_max_depth", "must be in (0, 50] mean free paths");
    opt_check(fin(o.subsurface_spread) && o.subsurface_spread >= 0 && o.subsurface_spread <= 100,
              "subsurface_spread", "must be in [0, 100]");
}

Renderer::Renderer(Scene scene, const geometry::Calibration &calib, const RenderOptions &opt)
    : scene_(std::move(scene)), calib_(calib), opt_(opt) {
    geometry::validate_calibration(calib_, "renderer calibration");
    validate_options(opt_);
    // About 16 bytes per subsample are kept: refuse what cannot reasonably fit in memory.
    const double subsamples =
        double(calib_.camera.width) * calib_.camera.height * opt_.supersample * opt_.supersample;
    if (subsamples > 4e8)
        throw Error("render: a " + std::to_string(calib_.camera.width) + "x" +
                    std::to_string(calib_.camera.height) + " camera with " +
                    std::to_string(opt_.supersample) + "x" + std::to_string(opt_.supersample) +
                    " subsamples needs too much memory; lower supersample");
    validate_scene(scene_, "scene" + (scene_.name.empty() ? "" : " '" + scene_.name + "'"));
    for (Object &o : scene_.objects)
        if (auto *m = std::get_if<Mesh>(&o.shape))
            if (m->nodes.empty())
                m->build();
    precompute();
}

namespace {

// Casts the rays of the camera: what one ray through camera pixel coordinates sees.
class Shader {
  public:
    Shader(const Scene &scene, const geometry::Calibration &calib, const RenderOptions &opt)
        : scene_(scene), calib_(calib), opt_(opt), projector_centre_(-(calib.R.t() * calib.T)) {}

    // `guess`: undistorted coordinates near those of px (the pixel centre's), to start Newton.
    Sample shade(cv::Point2d px, cv::Point2d guess) const {
        const geometry::Intrinsics &C = calib_.camera, &P = calib_.projector;
        Sample s;
        cv::Point2d u = geometry::undistort_point(C, px, guess);
        if (!std::isfinite(u.x) || !std::isfinite(u.y))
            return s;
        const Ray ray{cv::Vec3d(0, 0, 0), cv::normalize(cv::Vec3d(u.x, u.y, 1.0))};
        Hit h;
        if (!intersect(scene_, ray, 1e-6, std::numeric_limits<double>::infinity(), h))
            return s;
        s.hit = true;
        s.object = h.object;
        s.X = h.point;
        s.dir = ray.dir;
        s.n = h.normal.dot(ray.dir) > 0 ? -h.normal : h.normal;
        const Object &obj = scene_.objects[static_cast<size_t>(h.object)];
        s.albedo = albedo_at(obj.material, h.uv);
        const cv::Vec3d Xp = calib_.R * s.X + calib_.T;
        if (!(Xp[2] > 0))
            return s;
        s.in_front = true;
        s.p = geometry::project_point(P, {Xp[0], Xp[1], Xp[2]});
        if (!inside_projector(P, s.p))
            return s;
        cv::Vec3d L = projector_centre_ - s.X;
        const double dist = cv::norm(L);
        L *= 1.0 / dist;
        const double cosp = s.n.dot(L);
        if (!(cosp > 0))
            return s;
        if (opt_.shadows && occluded(scene_, Ray{s.X, L}, 1e-4, dist))
            return s;
        s.lit = true;
        double falloff = 1.0;
        if (opt_.inverse_square)
            falloff = (opt_.reference_distance_mm * opt_.reference_distance_mm) / (dist * dist);
        s.irradiance = cosp * falloff;
        return s;
    }

  private:
    const Scene &scene_;
    const geometry::Calibration &calib_;
    const RenderOptions &opt_;
    const cv::Vec3d projector_centre_; // camera frame
};

// Slices of the subsurface tail (in mean free paths): mean depth and energy share.
struct TailSlices {
    std::vector<double> depth, weight;
};
TailSlices tail_slices(int ns, double D) {
    TailSlices t;
    t.depth.resize(static_cast<size_t>(ns));
    t.weight.resize(static_cast<size_t>(ns));
    const double total = 1 - std::exp(-D);
    for (int k = 0; k < ns; ++k) {
        const double a = D * k / ns, b = D * (k + 1) / ns;
        const double ea = std::exp(-a), eb = std::exp(-b);
        t.weight[static_cast<size_t>(k)] = (ea - eb) / total;
        t.depth[static_cast<size_t>(k)] = (a * ea - b * eb) / (ea - eb) + 1.0;
    }
    return t;
}

// What the subsamples of one camera pixel add up to.
struct PixelLight {
    bool uniform = true;      // every subsample hits the centre's object and is lit
    double ambient = 0;       // DN
    double tail = 0;          // DN scattered below translucent surfaces
    Sample first_translucent; // where the tail enters when the centre is not translucent
    bool have_translucent = false;
};

// The direct taps of the n x n subsamples of pixel (x, y) (weights K x albedo x irradiance / n^2;
// the translucent share goes to the tail).
PixelLight subsample_taps(const Shader &shader, const Scene &scene, const geometry::Intrinsics &C,
                          const RenderOptions &opt, int x, int y, const Sample &c,
                          cv::Point2d centre_u, double K, std::vector<cv::Point2d> &offsets,
                          std::vector<RawTap> &taps) {
    const int n = opt.supersample;
    const double inv_n2 = 1.0 / (n * n);
    const int W = C.width;
    PixelLight l;
    l.uniform = c.hit && c.lit;
    subsample_offsets(n, std::uint64_t(y) * std::uint64_t(W) + std::uint64_t(x), offsets);
    for (int j = 0; j < n; ++j) {
        for (int i = 0; i < n; ++i) {
            const cv::Point2d o = offsets[static_cast<size_t>(j * n + i)];
            const cv::Point2d sp(x - 0.5 + o.x, y - 0.5 + o.y);
            // First-order start: the centre's coordinates moved by the offset.
            const cv::Point2d g(centre_u.x + (sp.x - x) / C.K(0, 0),
                                centre_u.y + (sp.y - y) / C.K(1, 1));
            const Sample s = shader.shade(sp, g);
            if (!s.hit) {
                l.uniform = false;
                continue;
            }
            if (s.object != c.object || !s.lit)
                l.uniform = false;
            l.ambient += K * s.albedo * opt.ambient * inv_n2;
            if (!s.lit)
                continue;
            const Material &m = scene.objects[static_cast<size_t>(s.object)].material;
            double w = K * s.albedo * s.irradiance * inv_n2;
            if (m.kind == MaterialKind::Translucent) {
                l.tail += w * (1 - m.direct_fraction);
                w *= m.direct_fraction;
                if (!l.have_translucent) {
                    l.first_translucent = s;
                    l.have_translucent = true;
                }
            }
            if (w > 0)
                taps.push_back({float(s.p.x), float(s.p.y), float(w), 0.f});
        }
    }
    return l;
}

// The subsurface tail, integrated along the camera ray below the surface at the pixel centre (or
// the first translucent subsample at an edge): one blurred tap per slice.
void tail_taps(const Scene &scene, const geometry::Calibration &calib, const RenderOptions &opt,
               const TailSlices &slices, const Sample &c, const PixelLight &l,
               std::vector<RawTap> &taps) {
    const geometry::Intrinsics &P = calib.projector;
    const double fp = 0.5 * (P.K(0, 0) + P.K(1, 1));
    const Sample *g =
        (c.hit && c.lit &&
         scene.objects[static_cast<size_t>(c.object)].material.kind == MaterialKind::Translucent)
            ? &c
            : (l.have_translucent ? &l.first_translucent : nullptr);
    if (!g)
        return;
    const Material &m = scene.objects[static_cast<size_t>(g->object)].material;
    for (size_t k = 0; k < slices.depth.size(); ++k) {
        const double d = slices.depth[k] * m.mean_free_path_mm;
        const cv::Vec3d Xk = g->X + d * g->dir;
        const cv::Vec3d Xp = calib.R * Xk + calib.T;
        if (!(Xp[2] > 0))
            continue;
        const cv::Point2d pk = geometry::project_point(P, {Xp[0], Xp[1], Xp[2]});
        if (!inside_projector(P, pk))
            continue;
        const double sigma = opt.subsurface_spread * d * fp / Xp[2];
        taps.push_back({float(pk.x), float(pk.y), float(l.tail * slices.weight[k]), float(sigma)});
    }
}

// Ground truth of one pixel centre.
void put_truth(const Scene &scene, const Sample &c, GroundTruth &truth, int x, int y) {
    float &depth = truth.depth.at<float>(y, x);
    auto &pt = truth.points.at<cv::Vec3f>(y, x);
    auto &nrm = truth.normal.at<cv::Vec3f>(y, x);
    int &id = truth.object_id.at<int>(y, x);
    if (c.hit) {
        depth = float(c.X[2]);
        pt = cv::Vec3f(float(c.X[0]), float(c.X[1]), float(c.X[2]));
        nrm = cv::Vec3f(float(c.n[0]), float(c.n[1]), float(c.n[2]));
        id = scene.objects[static_cast<size_t>(c.object)].id;
    } else {
        depth = kNaNf;
        pt = nrm = cv::Vec3f(kNaNf, kNaNf, kNaNf);
        id = -1;
    }
    truth.projector.at<cv::Vec2f>(y, x) =
        c.in_front ? cv::Vec2f(float(c.p.x), float(c.p.y)) : cv::Vec2f(kNaNf, kNaNf);
    truth.lit.at<uchar>(y, x) = c.lit ? 255 : 0;
}

// Blur levels: 0 = projector defocus only; then a geometric ladder of tail sigmas up to the
// largest tail sigma of `row_taps` (at most 200 px).
std::vector<double> tail_ladder(const std::vector<std::vector<RawTap>> &row_taps) {
    double max_sigma = 0;
    for (const auto &row : row_taps)
        for (const RawTap &t : row)
            max_sigma = std::max(max_sigma, double(t.sigma));
    max_sigma = std::min(max_sigma, 200.0);
    std::vector<double> ladder{0.0};
    for (double s = 0.5; ladder.back() < max_sigma; s *= 1.5)
        ladder.push_back(s);
    return ladder;
}

// Flattens the rows of taps into `taps` / `offsets` (pixel i owns taps[offsets[i] ..
// offsets[i + 1])), splitting each tail tap between the two nearest ladder levels.
void flatten_taps(std::vector<std::vector<RawTap>> &row_taps,
                  const std::vector<std::vector<std::uint32_t>> &row_counts,
                  const std::vector<double> &ladder, int W, int H, std::vector<Renderer::Tap> &taps,
                  std::vector<std::uint32_t> &offsets) {
    size_t total = 0;
    for (const auto &row : row_taps)
        total += row.size();
    taps.clear();
    taps.reserve(total + total / 8);
    offsets.assign(static_cast<size_t>(W) * H + 1, 0);
    size_t pix = 0;
    for (int y = 0; y < H; ++y) {
        const auto &row = row_taps[static_cast<size_t>(y)];
        size_t at = 0;
        for (int x = 0; x < W; ++x, ++pix) {
            const std::uint32_t cnt = row_counts[static_cast<size_t>(y)][static_cast<size_t>(x)];
            for (std::uint32_t k = 0; k < cnt; ++k, ++at) {
                const RawTap &t = row[at];
                if (t.sigma <= 0) {
                    taps.push_back({t.px, t.py, t.weight, 0});
                    continue;
                }
                const double s = std::min(double(t.sigma), ladder.back());
                size_t hi = 1;
                while (hi + 1 < ladder.size() && ladder[hi] < s)
                    ++hi;
                const double f =
                    std::clamp((s - ladder[hi - 1]) / (ladder[hi] - ladder[hi - 1]), 0.0, 1.0);
                if (f < 1)
                    taps.push_back({t.px, t.py, float(t.weight * (1 - f)), int(hi - 1)});
                if (f > 0)
                    taps.push_back({t.px, t.py, float(t.weight * f), int(hi)});
            }
            offsets[pix + 1] = static_cast<std::uint32_t>(taps.size());
        }
        row_taps[static_cast<size_t>(y)].clear();
        row_taps[static_cast<size_t>(y)].shrink_to_fit();
    }
}

} // namespace

void Renderer::precompute() {
    const geometry::Intrinsics &C = calib_.camera;
    const int W = C.width, H = C.height;
    const double K = full_scale() * opt_.gain * opt_.exposure;
    const Shader shader(scene_, calib_, opt_);

    // Ground truth at pixel centres.
    truth_.depth.create(H, W, CV_32F);
    truth_.points.create(H, W, CV_32FC3);
    truth_.normal.create(H, W, CV_32FC3);
    truth_.object_id.create(H, W, CV_32S);
    truth_.projector.create(H, W, CV_32FC2);
    truth_.lit.create(H, W, CV_8U);
    truth_.uniform.create(H, W, CV_8U);
    ambient_.create(H, W, CV_32F);
    const TailSlices slices = tail_slices(opt_.subsurface_slices, opt_.subsurface_max_depth);

    std::vector<std::vector<RawTap>> row_taps(static_cast<size_t>(H));
    std::vector<std::vector<std::uint32_t>> row_counts(static_cast<size_t>(H));
    cv::parallel_for_(cv::Range(0, H), [&](const cv::Range &range) {
        std::vector<cv::Point2d> offsets;
        for (int y = range.start; y < range.end; ++y) {
            auto &taps = row_taps[static_cast<size_t>(y)];
            auto &counts = row_counts[static_cast<size_t>(y)];
            counts.assign(static_cast<size_t>(W), 0);
            for (int x = 0; x < W; ++x) {
                const size_t before = taps.size();
                const cv::Point2d centre_u = geometry::undistort_point(C, {double(x), double(y)});
                const Sample c = shader.shade({double(x), double(y)}, centre_u);
                put_truth(scene_, c, truth_, x, y);
                const PixelLight l =
                    subsample_taps(shader, scene_, C, opt_, x, y, c, centre_u, K, offsets, taps);
                if (l.tail > 0)
                    tail_taps(scene_, calib_, opt_, slices, c, l, taps);
                truth_.uniform.at<uchar>(y, x) = l.uniform ? 255 : 0;
                ambient_.at<float>(y, x) = float(l.ambient);
                counts[static_cast<size_t>(x)] = static_cast<std::uint32_t>(taps.size() - before);
            }
        }
    });

    const std::vector<double> ladder = tail_ladder(row_taps);
    blur_sigmas_.clear();
    for (double s : ladder)
        blur_sigmas_.push_back(std::sqrt(opt_.projector_defocus * opt_.projector_defocus + s * s));
    flatten_taps(row_taps, row_counts, ladder, W, H, taps_, offsets_);
    level_used_.assign(blur_sigmas_.size(), false);
    for (const Tap &t : taps_)
        level_used_[static_cast<size_t>(t.level)] = true;
    pad_ = 1 + static_cast<int>(std::ceil(3 * blur_sigmas_.back()));
    // A wide blur level is smooth: it is computed and sampled on a coarser grid, step f (a power
    // of two) with f <= sigma / kStepPerSigma. Bilinear sampling of a Gaussian-blurred image at
    // that step errs by at most about 1.5 % of the pattern's amplitude at the worst-case
    // frequency (exp(-2 pi^2 u^2) (pi u f / sigma)^2 / 2 with u = sigma / period, largest at
    // u^2 = 1 / (2 pi^2)); the wide levels cost a few percent of full-resolution blurs.
    constexpr double kStepPerSigma = 2.5;
    constexpr int kMaxStep = 16;
    level_step_.assign(blur_sigmas_.size(), 1);
    for (size_t l = 1; l < blur_sigmas_.size(); ++l)
        while (level_step_[l] * 2 <= kMaxStep &&
               level_step_[l] * 2 * kStepPerSigma <= blur_sigmas_[l])
            level_step_[l] *= 2;
    const int step = *std::max_element(level_step_.begin(), level_step_.end());
    const auto round_up = [step](int v) { return (v + step - 1) / step * step; };
    padded_w_ = round_up(calib_.projector.width + 2 * pad_);
    padded_h_ = round_up(calib_.projector.height + 2 * pad_);
}

const std::vector<cv::Mat> &Renderer::emitted_levels(const cv::Mat &pattern) const {
    // Per-thread buffers, reused frame after frame (fresh multi-megabyte images per frame cost
    // more in page faults than the blurs).
    thread_local cv::Mat lin, padded;
    thread_local std::vector<cv::Mat> reduced, levels;
    const geometry::Intrinsics &P = calib_.projector;
    if (pattern.empty() || pattern.channels() != 1 ||
        (pattern.depth() != CV_8U && pattern.depth() != CV_16U && pattern.depth() != CV_32F))
        throw Error("render: pattern must be one channel, 8-bit, 16-bit or 32-bit float");
    if (pattern.cols != P.width || pattern.rows != P.height)
        throw Error("render: pattern is " + std::to_string(pattern.cols) + "x" +
                    std::to_string(pattern.rows) + ", the projector is " + std::to_string(P.width) +
                    "x" + std::to_string(P.height));
    const double g = opt_.projector_gamma;
    lin.create(P.height, P.width, CV_32F);
    if (pattern.depth() == CV_8U) {
        float lut[256];
        for (int v = 0; v < 256; ++v)
            lut[v] = float(std::pow(v / 255.0, g));
        for (int y = 0; y < P.height; ++y) {
            const uchar *s = pattern.ptr<uchar>(y);
            float *d = lin.ptr<float>(y);
            for (int x = 0; x < P.width; ++x)
                d[x] = lut[s[x]];
        }
    } else if (pattern.depth() == CV_16U) {
        std::vector<float> lut(65536);
        for (int v = 0; v < 65536; ++v)
            lut[static_cast<size_t>(v)] = float(std::pow(v / 65535.0, g));
        for (int y = 0; y < P.height; ++y) {
            const ushort *s = pattern.ptr<ushort>(y);
            float *d = lin.ptr<float>(y);
            for (int x = 0; x < P.width; ++x)
                d[x] = lut[s[x]];
        }
    } else {
        for (int y = 0; y < P.height; ++y) {
            const float *s = pattern.ptr<float>(y);
            float *d = lin.ptr<float>(y);
            for (int x = 0; x < P.width; ++x) {
                const float v = std::isfinite(s[x]) ? std::clamp(s[x], 0.f, 1.f) : 0.f;
                d[x] = g == 1.0 ? v : float(std::pow(double(v), g));
            }
        }
    }
    cv::copyMakeBorder(lin, padded, pad_, padded_h_ - P.height - pad_, pad_,
                       padded_w_ - P.width - pad_, cv::BORDER_CONSTANT, cv::Scalar(0));
    const int max_step = *std::max_element(level_step_.begin(), level_step_.end());
    box_pyramid(padded, max_step, reduced); // once per frame, shared by the levels
    levels.resize(blur_sigmas_.size());
    for (size_t l = 0; l < levels.size(); ++l) {
        if (l > 0 && !level_used_[l])
            levels[l].release();
        else
            blur_level(reduced, blur_sigmas_[l], level_step_[l], levels[l]);
    }
    return levels;
}

cv::Mat blur_on_grid(const cv::Mat &image, double sigma, int step) {
    if (image.type() != CV_32F || step < 1 || (step & (step - 1)) != 0 || image.cols % step ||
        image.rows % step)
        throw Error("render: blur_on_grid needs a float image whose sizes the power-of-two step "
                    "divides");
    std::vector<cv::Mat> reduced;
    box_pyramid(image, step, reduced);
    cv::Mat out;
    blur_level(reduced, sigma, step, out);
    return out.datastart == image.datastart ? out.clone() : out;
}

float sample_on_grid(const cv::Mat &grid, int step, float x, float y) {
    const float f = float(step);
    const float fx = (x - (f - 1.f) / 2.f) / f, fy = (y - (f - 1.f) / 2.f) / f;
    const int x0 = int(std::floor(fx)), y0 = int(std::floor(fy));
    if (x0 < 0 || y0 < 0 || x0 + 1 >= grid.cols || y0 + 1 >= grid.rows)
        throw Error("render: sample_on_grid outside the grid");
    const float ax = fx - float(x0), ay = fy - float(y0);
    const float *p = grid.ptr<float>(y0) + x0;
    const size_t stride = grid.step1();
    const float top = p[0] + ax * (p[1] - p[0]);
    const float bot = p[stride] + ax * (p[stride + 1] - p[stride]);
    return top + ay * (bot - top);
}

cv::Mat Renderer::render_linear(const cv::Mat &pattern) const {
    const int W = calib_.camera.width, H = calib_.camera.height;
    // Level 0 also validates the pattern.
    const std::vector<cv::Mat> &levels = emitted_levels(pattern); // also validates the pattern
    // Per level: image, row stride, and the map from projector pixels to its grid (pixel j of a
    // step-f grid averages padded pixels [j f, (j + 1) f): its centre is j f + (f - 1) / 2).
    std::vector<const float *> base(levels.size(), nullptr);
    std::vector<size_t> strides(levels.size(), 0);
    std::vector<float> scale(levels.size(), 1.f), shift(levels.size(), 0.f);
    for (size_t l = 0; l < levels.size(); ++l) {
        if (levels[l].empty())
            continue;
        base[l] = levels[l].ptr<float>(0);
        strides[l] = static_cast<size_t>(levels[l].step1());
        const float f = float(level_step_[l]);
        scale[l] = 1.f / f;
        shift[l] = (float(pad_) - (f - 1.f) / 2.f) / f;
    }
    cv::Mat out(H, W, CV_32F);
    cv::parallel_for_(cv::Range(0, H), [&](const cv::Range &r) {
        for (int y = r.start; y < r.end; ++y) {
            float *o = out.ptr<float>(y);
            const float *amb = ambient_.ptr<float>(y);
            for (int x = 0; x < W; ++x) {
                const size_t pix = static_cast<size_t>(y) * W + x;
                float acc = amb[x];
                for (std::uint32_t k = offsets_[pix]; k < offsets_[pix + 1]; ++k) {
                    const Tap &t = taps_[k];
                    const size_t l = static_cast<size_t>(t.level);
                    const float fx = t.px * scale[l] + shift[l], fy = t.py * scale[l] + shift[l];
                    const int x0 = int(fx), y0 = int(fy); // > 0: the border is wider than a step
                    const float ax = fx - float(x0), ay = fy - float(y0);
                    const size_t stride = strides[l];
                    const float *p = base[l] + static_cast<size_t>(y0) * stride + x0;
                    const float top = p[0] + ax * (p[1] - p[0]);
                    const float bot = p[stride] + ax * (p[stride + 1] - p[stride]);
                    acc += t.weight * (top + ay * (bot - top));
                }
                o[x] = acc;
            }
        }
    });
    return out;
}

cv::Mat Renderer::render(const cv::Mat &pattern, int frame_index) const {
    cv::Mat lin = render_linear(pattern);
    if (opt_.camera_defocus > 0)
        cv::GaussianBlur(lin, lin, cv::Size(0, 0), opt_.camera_defocus, opt_.camera_defocus,
                         cv::BORDER_REPLICATE);
    const int W = lin.cols, H = lin.rows;
    const double fs = full_scale();
    cv::Mat out(H, W, opt_.bits == 16 ? CV_16U : CV_8U);
    const std::uint64_t frame_key =
        splitmix64(opt_.seed) ^
        splitmix64(0x5bd1e995ULL + std::uint64_t(std::int64_t(frame_index)));
    cv::parallel_for_(cv::Range(0, H), [&](const cv::Range &r) {
        for (int y = r.start; y < r.end; ++y) {
            cv::RNG rng(splitmix64(frame_key + std::uint64_t(y) * 0x9e3779b97f4a7c15ULL) | 1);
            const float *l = lin.ptr<float>(y);
            for (int x = 0; x < W; ++x) {
                double v = l[x];
                double var = opt_.noise_sigma * opt_.noise_sigma;
                if (opt_.electrons_per_dn > 0)
                    var += std::max(v, 0.0) / opt_.electrons_per_dn;
                if (var > 0)
                    v += rng.gaussian(std::sqrt(var));
                v = std::clamp(std::round(v), 0.0, fs);
                if (opt_.bits == 16)
                    out.ptr<ushort>(y)[x] = static_cast<ushort>(v);
                else
                    out.ptr<uchar>(y)[x] = static_cast<uchar>(v);
            }
        }
    });
    return out;
}

cv::Mat Renderer::render_uniform(double v, int frame_index) const {
    if (!std::isfinite(v) || v < 0 || v > 1)
        throw Error("render_uniform: value must be in [0, 1]");
    cv::Mat p(calib_.projector.height, calib_.projector.width, CV_32F, cv::Scalar(v));
    return render(p, frame_index);
}

} // namespace fringe::render
