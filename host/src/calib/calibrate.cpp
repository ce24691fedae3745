// Camera, projector and pose calibration from board views (see calibrate.hpp).
#include "calib/calibrate.hpp"

#include "calib/capture_set.hpp"

#include "core/error.hpp"
#include "io/atomic.hpp"
#include "core/json_text.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

namespace fringe::calib {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr double kPi = 3.14159265358979323846;
const float kNaNf = std::numeric_limits<float>::quiet_NaN();

bool finite(const cv::Point2f &p) {
    return std::isfinite(p.x) && std::isfinite(p.y);
}

double angle_deg(const cv::Vec3d &a, const cv::Vec3d &b) {
    const double c = a.dot(b) / (cv::norm(a) * cv::norm(b));
    return std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / kPi;
}

double median(std::vector<double> v) {
    if (v.empty())
        return 0;
    std::sort(v.begin(), v.end());
    const size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string list_rejections(const std::vector<ViewData> &views) {
    std::string s;
    for (const auto &v : views)
        if (!v.rejected.empty())
            s += "\n  view " + v.name + ": " + v.rejected;
    return s;
}

int dist_flags(const CalibParams &p) {
    return p.estimate_k3 ? 0 : cv::CALIB_FIX_K3;
}

// Corners of one view that both devices see, with their board coordinates.
struct Correspondences {
    std::vector<cv::Point3f> object;
    std::vector<cv::Point2f> camera, projector;
};

Correspondences both(const ViewData &v, const BoardSpec &b) {
    Correspondences c;
    for (size_t k = 0; k < v.board.ids.size(); ++k) {
        if (!finite(v.projector[k]))
            continue;
        c.object.push_back(board_corner(b, v.board.ids[k]));
        c.camera.push_back(v.board.image[k]);
        c.projector.push_back(v.projector[k]);
    }
    return c;
}

// Projects board points for a camera pose (rvec, tvec) into the camera and, through (R, T), the
// projector.
void project_both(const Correspondences &c, const geometry::Calibration &cal, const cv::Vec3d &rvec,
                  const cv::Vec3d &tvec, std::vector<cv::Point2f> &cam,
                  std::vector<cv::Point2f> &proj) {
    cv::projectPoints(c.object, rvec, tvec, cv::Mat(cal.camera.K), cv::Mat(cal.camera.dist), cam);
    cv::Matx33d Rc;
    cv::Rodrigues(rvec, Rc);
    const cv::Matx33d Rp = cal.R * Rc;
    const cv::Vec3d tp = cal.R * tvec + cal.T;
    cv::Vec3d rp;
    cv::Rodrigues(Rp, rp);
    cv::projectPoints(c.object, rp, tp, cv::Mat(cal.projector.K), cv::Mat(cal.projector.dist),
                      proj);
}

std::vector<double> residual_vector(const Correspondences &c, const geometry::Calibration &cal,
                                    const cv::Vec3d &rvec, const cv::Vec3d &tvec) {
    std::vector<cv::Point2f> cam, proj;
    project_both(c, cal, rvec, tvec, cam, proj);
    std::vector<double> r;
    r.reserve(4 * cam.size());
    for (size_t i = 0; i < cam.size(); ++i) {
        r.push_back(c.camera[i].x - cam[i].x);
        r.push_back(c.camera[i].y - cam[i].y);
        r.push_back(c.projector[i].x - proj[i].x);
        r.push_back(c.projector[i].y - proj[i].y);
    }
    return r;
}

// The board pose that best explains both devices' observations (Levenberg-Marquardt on the six
// pose parameters, numeric Jacobian), starting from the camera-only PnP solution.
void joint_pose(const Correspondences &c, const geometry::Calibration &cal, cv::Vec3d &rvec,
                cv::Vec3d &tvec) {
    cv::solvePnP(c.object, c.camera, cv::Mat(cal.camera.K), cv::Mat(cal.camera.dist), rvec, tvec);
    double lambda = 1e-3;
    auto cost = [](const std::vector<double> &r) {
        double s = 0;
        for (double x : r)
            s += x * x;
        return s;
    };
    std::vector<double> r = residual_vector(c, cal, rvec, tvec);
    double e = cost(r);
    for (int it = 0; it < 30; ++it) {
        const int m = static_cast<int>(r.size());
        cv::Mat J(m, 6, CV_64F);
        for (int k = 0; k < 6; ++k) {
            cv::Vec3d rv = rvec, tv = tvec;
            const double h = k < 3 ? 1e-7 : 1e-5;
            (k < 3 ? rv[k] : tv[k - 3]) += h;
            const auto r2 = residual_vector(c, cal, rv, tv);
            for (int i = 0; i < m; ++i)
                J.at<double>(i, k) = (r2[static_cast<size_t>(i)] - r[static_cast<size_t>(i)]) / h;
        }
        const cv::Mat rm(m, 1, CV_64F, r.data());
        cv::Mat A = J.t() * J, g = J.t() * rm;
        bool improved = false;
        for (int tries = 0; tries < 10 && !improved; ++tries) {
            cv::Mat Ad = A.clone();
            for (int k = 0; k < 6; ++k)
                Ad.at<double>(k, k) *= 1 + lambda;
            cv::Mat d;
            cv::solve(Ad, -g, d, cv::DECOMP_CHOLESKY);
            cv::Vec3d rv = rvec, tv = tvec;
            for (int k = 0; k < 3; ++k) {
                rv[k] += d.at<double>(k);
                tv[k] += d.at<double>(k + 3);
            }
            const auto r2 = residual_vector(c, cal, rv, tv);
            const double e2 = cost(r2);
            if (e2 < e) {
                improved = true;
                const bool done = e - e2 < 1e-12 * (1 + e);
                rvec = rv;
                tvec = tv;
                r = r2;
                e = e2;
                lambda = std::max(lambda / 10, 1e-9);
                if (done)
                    return;
            } else {
                lambda *= 10;
            }
        }
        if (!improved)
            return;
    }
}

double rms_of(const std::vector<cv::Point2f> &res) {
    if (res.empty())
        return 0;
    double s = 0;
    for (const auto &d : res)
        s += d.x * d.x + d.y * d.y;
    return std::sqrt(s / static_cast<double>(res.size()));
}

geometry::Intrinsics intrinsics(cv::Size sz, const cv::Mat &K, const cv::Mat &d) {
    geometry::Intrinsics in;
    in.width = sz.width;
    in.height = sz.height;
    in.K = cv::Matx33d(K);
    for (int i = 0; i < 5; ++i)
        in.dist[i] = i < static_cast<int>(d.total()) ? d.at<double>(i) : 0.0;
    return in;
}

// One calibration pass over the given usable views.
CalibResult calibrate_once(const std::vector<ViewData> &views, const std::vector<size_t> &use,
                           const BoardSpec &board, cv::Size proj_size, const CalibParams &p) {
    const cv::Size cam_size = views[use[0]].camera_size;
    std::vector<std::vector<cv::Point3f>> obj_c, obj_b;
    std::vector<std::vector<cv::Point2f>> img_c, img_bc, img_bp;
    for (size_t u : use) {
        const ViewData &v = views[u];
        std::vector<cv::Point3f> o;
        for (int id : v.board.ids)
            o.push_back(board_corner(board, id));
        obj_c.push_back(o);
        img_c.push_back(v.board.image);
        const Correspondences c = both(v, board);
        obj_b.push_back(c.object);
        img_bc.push_back(c.camera);
        img_bp.push_back(c.projector);
    }
    CalibResult res;
    cv::Mat Kc, dc, Kp, dp;
    std::vector<cv::Mat> rv, tv, rvp, tvp;
    const cv::TermCriteria crit(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-10);
    try {
        cv::calibrateCamera(obj_c, img_c, cam_size, Kc, dc, rv, tv, dist_flags(p), crit);
    } catch (const cv::Exception &e) {
        throw Error("camera calibration failed (" + e.msg + ")");
    }
    // Degenerate poses: board normals (third column of each rotation) nearly parallel.
    std::vector<cv::Vec3d> normals;
    for (const auto &r : rv) {
        cv::Matx33d R;
        cv::Rodrigues(r, R);
        normals.push_back(cv::Vec3d(R(0, 2), R(1, 2), R(2, 2)));
    }
    double spread = 0;
    for (size_t i = 0; i < normals.size(); ++i)
        for (size_t j = i + 1; j < normals.size(); ++j)
            spread = std::max(spread, angle_deg(normals[i], normals[j]));
    res.normal_spread_deg = spread;
    if (spread < p.min_normal_spread_deg) {
        std::string names;
        for (size_t u : use)
            names += (names.empty() ? "" : ", ") + views[u].name;
        throw Error("degenerate poses: the board normals of views " + names + " are all within " +
                    cv::format("%.1f", spread) + " degrees of each other (need " +
                    cv::format("%.1f", p.min_normal_spread_deg) +
                    "); tilt the board differently between views");
    }
    try {
        cv::calibrateCamera(obj_b, img_bp, proj_size, Kp, dp, rvp, tvp, dist_flags(p), crit);
    } catch (const cv::Exception &e) {
        throw Error("projector calibration failed (" + e.msg + ")");
    }
    cv::Mat R, T, E, F;
    int flags = dist_flags(p) |
                (p.refine_intrinsics ? cv::CALIB_USE_INTRINSIC_GUESS : cv::CALIB_FIX_INTRINSIC);
    try {
        res.stereo_rms = cv::stereoCalibrate(obj_b, img_bc, img_bp, Kc, dc, Kp, dp, cam_size, R, T,
                                             E, F, flags, crit);
    } catch (const cv::Exception &e) {
        throw Error("stereo calibration failed (" + e.msg + ")");
    }
    if (!std::isfinite(res.stereo_rms))
        throw Error("stereo calibration diverged (non-finite error)");
    res.calib.camera = intrinsics(cam_size, Kc, dc);
    res.calib.projector = intrinsics(proj_size, Kp, dp);
    res.calib.R = cv::Matx33d(R);
    res.calib.T = cv::Vec3d(T.at<double>(0), T.at<double>(1), T.at<double>(2));
    geometry::validate_calibration(res.calib, "calibration result");

    // Per-view errors with the final model and a joint board pose.
    double sc = 0, sp = 0;
    size_t nc = 0, np = 0;
    for (size_t i = 0; i < views.size(); ++i) {
        ViewReport vr;
        vr.name = views[i].name;
        vr.corners = static_cast<int>(views[i].board.ids.size());
        vr.projector_corners = views[i].projector_corners;
        vr.reason = views[i].rejected;
        const bool used = std::find(use.begin(), use.end(), i) != use.end();
        if (used) {
            const Correspondences c = both(views[i], board);
            cv::Vec3d rvec, tvec;
            joint_pose(c, res.calib, rvec, tvec);
            std::vector<cv::Point2f> cam, proj;
            project_both(c, res.calib, rvec, tvec, cam, proj);
            for (size_t k = 0; k < cam.size(); ++k) {
                vr.camera_points.push_back(c.camera[k]);
                vr.camera_residuals.push_back(c.camera[k] - cam[k]);
                vr.projector_points.push_back(c.projector[k]);
                vr.projector_residuals.push_back(c.projector[k] - proj[k]);
            }
            vr.camera_rms = rms_of(vr.camera_residuals);
            vr.projector_rms = rms_of(vr.projector_residuals);
            for (const auto &d : vr.camera_residuals)
                sc += d.x * d.x + d.y * d.y;
            for (const auto &d : vr.projector_residuals)
                sp += d.x * d.x + d.y * d.y;
            nc += vr.camera_residuals.size();
            np += vr.projector_residuals.size();
            cv::Matx33d Rb;
            cv::Rodrigues(rvec, Rb);
            vr.normal = cv::Vec3d(Rb(0, 2), Rb(1, 2), Rb(2, 2));
            if (vr.normal[2] > 0)
                vr.normal = -vr.normal;
            vr.distance_mm = cv::norm(tvec);
            vr.used = true;
        }
        res.views.push_back(vr);
    }
    res.camera_rms = nc ? std::sqrt(sc / static_cast<double>(nc)) : 0;
    res.projector_rms = np ? std::sqrt(sp / static_cast<double>(np)) : 0;
    return res;
}

std::vector<size_t> usable(const std::vector<ViewData> &views) {
    std::vector<size_t> u;
    for (size_t i = 0; i < views.size(); ++i)
        if (views[i].rejected.empty())
            u.push_back(i);
    return u;
}

void require_views(const std::vector<ViewData> &views, const CalibParams &p) {
    const size_t n = usable(views).size();
    if (static_cast<int>(n) < p.min_views)
        throw Error("too few usable views: " + std::to_string(n) + " of " +
                    std::to_string(views.size()) + " (need " + std::to_string(p.min_views) + ")" +
                    list_rejections(views));
}

} // namespace

std::vector<cv::Point2f> map_to_projector(const cv::Mat &proj_x, const cv::Mat &proj_y,
                                          const std::vector<cv::Point2f> &camera_points,
                                          const CalibParams &p) {
    std::vector<cv::Point2f> out(camera_points.size(), cv::Point2f(kNaNf, kNaNf));
    if (proj_x.empty() || proj_y.empty() || proj_x.size() != proj_y.size() ||
        proj_x.type() != CV_32F || proj_y.type() != CV_32F)
        throw Error("map_to_projector: both coordinate maps must be CV_32F of one size");
    const int w = p.window;
    std::vector<cv::Point2f> src, dst;
    for (size_t k = 0; k < camera_points.size(); ++k) {
        const cv::Point2f c = camera_points[k];
        if (!finite(c))
            continue;
        const int cx = static_cast<int>(std::lround(c.x)), cy = static_cast<int>(std::lround(c.y));
        src.clear();
        dst.clear();
        for (int y = std::max(0, cy - w); y <= std::min(proj_x.rows - 1, cy + w); ++y) {
            const float *px = proj_x.ptr<float>(y), *py = proj_y.ptr<float>(y);
            for (int x = std::max(0, cx - w); x <= std::min(proj_x.cols - 1, cx + w); ++x) {
                if (!std::isfinite(px[x]) || !std::isfinite(py[x]))
                    continue;
                // Centred on the corner: keeps the fit well conditioned.
                src.emplace_back(static_cast<float>(x) - c.x, static_cast<float>(y) - c.y);
                dst.emplace_back(px[x], py[x]);
            }
        }
        if (static_cast<int>(src.size()) < p.min_window_points)
            continue;
        cv::Mat inliers;
        cv::Mat H;
        try {
            H = cv::findHomography(src, dst, cv::RANSAC, p.ransac_px, inliers, 2000, 0.999);
        } catch (const cv::Exception &) {
            continue;
        }
        if (H.empty() || cv::countNonZero(inliers) < p.min_window_points)
            continue;
        // The corner is the window's origin: its image is H's last column, dehomogenised.
        const double z = H.at<double>(2, 2);
        if (!(std::fabs(z) > 1e-12))
            continue;
        const cv::Point2f q(static_cast<float>(H.at<double>(0, 2) / z),
                            static_cast<float>(H.at<double>(1, 2) / z));
        if (finite(q))
            out[k] = q;
    }
    return out;
}

ViewData process_view(const std::string &name, const io::FrameStack &frames,
                      const patterns::PatternSet &set, const BoardSpec &board,
                      const CalibParams &p) {
    ViewData v;
    v.name = name;
    v.camera_size = frames.size();
    try {
        const int expected = patterns::expected_frames(set, "calib set");
        if (static_cast<int>(frames.frames.size()) != expected)
            throw Error(std::to_string(frames.frames.size()) +
                        " frames captured, the calib set has " + std::to_string(expected));
        for (size_t i = 0; i < frames.frames.size(); ++i) {
            const cv::Mat &f = frames.frames[i];
            if (f.empty() || f.size() != frames.frames[0].size() || f.channels() != 1 ||
                (f.depth() != CV_8U && f.depth() != CV_16U) ||
                f.depth() != frames.frames[0].depth() ||
                (f.depth() == CV_16U) != (frames.bits == 16))
                throw Error(io::frame_name(static_cast<int>(i)) +
                            ": empty, or not of the size and bit depth of frame 0");
        }
        if (set.white_frame < 0)
            throw Error("the pattern set has no white frame");
        v.board =
            detect_board(board, frames.frames[static_cast<size_t>(set.white_frame)], p.detect);
        if (!v.board.found()) {
            v.rejected = "board not found in the white frame " + io::frame_name(set.white_frame) +
                         " (" + v.board.failure + ")";
            return v;
        }
        cv::Mat px, py, mod, phase, mean, reason;
        decode::gray_psp_reference(set, patterns::Axis::X, frames, p.decode, px, mod, phase, mean,
                                   reason);
        cv::Mat reason_y;
        decode::gray_psp_reference(set, patterns::Axis::Y, frames, p.decode, py, mod, phase, mean,
                                   reason_y);
        v.projector = map_to_projector(px, py, v.board.image, p);
        for (const auto &q : v.projector)
            v.projector_corners += finite(q);
        const int n = static_cast<int>(v.board.ids.size());
        if (v.projector_corners <
            std::max(6, static_cast<int>(std::ceil(p.min_projector_fraction * n)))) {
            // Say what went wrong in the decoding, from the commonest reason near the board.
            std::vector<int> count(decode::kReasonCount, 0);
            for (const auto &c : v.board.image) {
                const int x = std::clamp(static_cast<int>(c.x), 0, reason.cols - 1);
                const int y = std::clamp(static_cast<int>(c.y), 0, reason.rows - 1);
                ++count[reason.at<unsigned char>(y, x)];
                ++count[reason_y.at<unsigned char>(y, x)];
            }
            int worst = 1;
            for (int r = 1; r < decode::kReasonCount; ++r)
                if (count[static_cast<size_t>(r)] > count[static_cast<size_t>(worst)])
                    worst = r;
            v.rejected = "decode failed: only " + std::to_string(v.projector_corners) + " of " +
                         std::to_string(n) + " corners have projector coordinates" +
                         (count[static_cast<size_t>(worst)] > 0
                              ? std::string(" (commonest decode failure at the corners: ") +
                                    decode::reason_name(static_cast<std::uint8_t>(worst)) + ")"
                              : std::string());
        }
    } catch (const Error &e) {
        v.rejected = e.what();
    } catch (const cv::Exception &e) {
        v.rejected = "OpenCV error (" + e.msg + ")";
    }
    return v;
}

CalibResult calibrate_views(const std::vector<ViewData> &views_in, const BoardSpec &board,
                            cv::Size projector_size, const CalibParams &p) {
    std::vector<ViewData> views = views_in;
    require_views(views, p);
    const cv::Size cam = views[usable(views)[0]].camera_size;
    for (auto &v : views)
        if (v.rejected.empty() && v.camera_size != cam)
            v.rejected = "frames are " + std::to_string(v.camera_size.width) + "x" +
                         std::to_string(v.camera_size.height) + ", other views " +
                         std::to_string(cam.width) + "x" + std::to_string(cam.height);
    require_views(views, p);
    CalibResult r = calibrate_once(views, usable(views), board, projector_size, p);
    // Reject outlier views once and calibrate again without them.
    std::vector<double> ec, ep;
    for (const auto &v : r.views)
        if (v.used) {
            ec.push_back(v.camera_rms);
            ep.push_back(v.projector_rms);
        }
    const double lim_c = std::max(p.outlier_factor * median(ec), p.outlier_floor_camera_px);
    const double lim_p = std::max(p.outlier_factor * median(ep), p.outlier_floor_projector_px);
    bool changed = false;
    for (size_t i = 0; i < views.size(); ++i) {
        const ViewReport &v = r.views[i];
        if (!v.used)
            continue;
        if (v.camera_rms > lim_c || v.projector_rms > lim_p) {
            views[i].rejected = cv::format("outlier: reprojection RMS %.3f px camera, %.3f px "
                                           "projector (limits %.3f, %.3f)",
                                           v.camera_rms, v.projector_rms, lim_c, lim_p);
            changed = true;
        }
    }
    if (changed) {
        require_views(views, p);
        r = calibrate_once(views, usable(views), board, projector_size, p);
    }
    return r;
}

std::string report_json(const CalibResult &r, const BoardSpec &board) {
    json j;
    j["board"] = board_to_string(board);
    j["camera_rms_px"] = r.camera_rms;
    j["projector_rms_px"] = r.projector_rms;
    j["stereo_rms_px"] = r.stereo_rms;
    j["normal_spread_deg"] = r.normal_spread_deg;
    const auto &c = r.calib;
    j["camera"] = {{"fx", c.camera.K(0, 0)},
                   {"fy", c.camera.K(1, 1)},
                   {"cx", c.camera.K(0, 2)},
                   {"cy", c.camera.K(1, 2)},
                   {"distortion", std::vector<double>(c.camera.dist.val, c.camera.dist.val + 5)}};
    j["projector"] = {
        {"fx", c.projector.K(0, 0)},
        {"fy", c.projector.K(1, 1)},
        {"cx", c.projector.K(0, 2)},
        {"cy", c.projector.K(1, 2)},
        {"distortion", std::vector<double>(c.projector.dist.val, c.projector.dist.val + 5)}};
    j["baseline_mm"] = cv::norm(c.T);
    json views = json::array(), rejected = json::array();
    int used = 0;
    for (const auto &v : r.views) {
        json e = {{"name", v.name},
                  {"used", v.used},
                  {"corners", v.corners},
                  {"projector_corners", v.projector_corners}};
        if (v.used) {
            ++used;
            e["camera_rms_px"] = v.camera_rms;
            e["projector_rms_px"] = v.projector_rms;
            e["normal"] = {v.normal[0], v.normal[1], v.normal[2]};
            e["tilt_deg"] = angle_deg(-v.normal, cv::Vec3d(0, 0, 1));
            e["distance_mm"] = v.distance_mm;
        } else {
            e["reason"] = v.reason;
            rejected.push_back({{"view", v.name}, {"reason", v.reason}});
        }
        views.push_back(e);
    }
    j["views_used"] = used;
    j["views"] = views;
    j["rejected"] = rejected;
    return json_text(j, 2) + "\n";
}

cv::Mat residual_picture(const CalibResult &r, double *scale_used) {
    const auto &c = r.calib;
    const int ch = c.camera.height, cw = c.camera.width;
    const double ps = static_cast<double>(ch) / c.projector.height; // projector panel scale
    const int pw = static_cast<int>(std::lround(c.projector.width * ps));
    const int gap = 10, top = 24;
    cv::Mat img(ch + top, cw + gap + pw, CV_8UC3, cv::Scalar(255, 255, 255));
    // Scale so that the 95th percentile residual draws 25 px long.
    std::vector<double> len;
    for (const auto &v : r.views) {
        for (const auto &d : v.camera_residuals)
            len.push_back(std::hypot(d.x, d.y));
        for (const auto &d : v.projector_residuals)
            len.push_back(std::hypot(d.x, d.y) * ps);
    }
    std::sort(len.begin(), len.end());
    const double p95 = len.empty() ? 0 : len[static_cast<size_t>(0.95 * (len.size() - 1))];
    const double scale = p95 > 1e-9 ? 25.0 / p95 : 1.0;
    if (scale_used)
        *scale_used = scale;
    cv::rectangle(img, cv::Rect(0, top, cw, ch), cv::Scalar(0, 0, 0));
    cv::rectangle(img, cv::Rect(cw + gap, top, pw, ch), cv::Scalar(0, 0, 0));
    cv::putText(img, cv::format("camera (rms %.3f px)", r.camera_rms), cv::Point(4, 17),
                cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    cv::putText(img,
                cv::format("projector (rms %.3f px)   residuals x%.0f", r.projector_rms, scale),
                cv::Point(cw + gap + 4, 17), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
    int n_used = 0;
    for (const auto &v : r.views)
        n_used += v.used;
    int k = 0;
    for (const auto &v : r.views) {
        if (!v.used)
            continue;
        cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(180 * k / std::max(1, n_used), 255, 200)), bgr;
        cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
        const cv::Vec3b col = bgr.at<cv::Vec3b>(0, 0);
        const cv::Scalar colour(col[0], col[1], col[2]);
        ++k;
        auto draw = [&](const cv::Point2f &p, const cv::Point2f &d, double s, cv::Point2d off) {
            const cv::Point2d a(off.x + p.x * s, off.y + p.y * s);
            const cv::Point2d b(a.x + d.x * s * scale, a.y + d.y * s * scale);
            const int sh = 4; // fixed-point sub-pixel drawing
            auto fx = [&](cv::Point2d q) {
                return cv::Point(static_cast<int>(std::lround(q.x * (1 << sh))),
                                 static_cast<int>(std::lround(q.y * (1 << sh))));
            };
            cv::circle(img, fx(a), 1 << sh, colour, 1, cv::LINE_AA, sh);
            cv::line(img, fx(a), fx(b), colour, 1, cv::LINE_AA, sh);
        };
        for (size_t i = 0; i < v.camera_points.size(); ++i)
            draw(v.camera_points[i], v.camera_residuals[i], 1.0, cv::Point2d(0, top));
        for (size_t i = 0; i < v.projector_points.size(); ++i)
            draw(v.projector_points[i], v.projector_residuals[i], ps, cv::Point2d(cw + gap, top));
    }
    return img;
}

CalibResult run_calibration(const BoardSpec &board, const std::string &patterns_dir,
                            const std::string &views_dir, const std::string &out_path,
                            const CalibParams &p, std::FILE *log) {
    const patterns::PatternSet set = load_calib_set(patterns_dir);
    const std::string where = (fs::path(patterns_dir) / "manifest.json").string();
    const int count = patterns::expected_frames(set, where);
    std::error_code ec;
    if (!fs::is_directory(views_dir, ec))
        throw Error(views_dir + ": --views is not a directory");
    std::vector<std::string> dirs;
    for (const auto &e : fs::directory_iterator(views_dir, ec))
        if (e.is_directory() && e.path().filename().string()[0] != '.') // .patterns, .rejected
            dirs.push_back(e.path().string());
    if (ec)
        throw Error(views_dir + ": cannot list the directory (" + ec.message() + ")");
    std::sort(dirs.begin(), dirs.end());
    if (dirs.empty())
        throw Error(views_dir + ": no pose folders (one sub-folder of frames per board pose)");
    std::vector<ViewData> views;
    for (const auto &d : dirs) {
        const std::string name = fs::path(d).filename().string();
        ViewData v;
        try {
            const io::FrameStack frames = io::load_frames(d, count);
            v = process_view(name, frames, set, board, p);
        } catch (const Error &e) {
            v.name = name;
            v.rejected = e.what();
        }
        if (!v.rejected.empty() && log)
            std::fprintf(log, "fringe calibrate: view %s rejected: %s\n", name.c_str(),
                         v.rejected.c_str());
        views.push_back(v);
    }
    CalibResult r = calibrate_views(views, board, cv::Size(set.width, set.height), p);
    if (log)
        for (const auto &v : r.views)
            if (!v.used && v.reason.rfind("outlier", 0) == 0)
                std::fprintf(log, "fringe calibrate: view %s rejected: %s\n", v.name.c_str(),
                             v.reason.c_str());
    geometry::save_calibration(r.calib, out_path);
    const fs::path dir = fs::path(out_path).parent_path();
    const std::string rep = (dir / "calib_report.json").string();
    std::ofstream out(rep);
    out << report_json(r, board);
    out.close();
    if (!out)
        throw Error(rep + ": cannot write the report");
    const std::string pic = (dir / "calib_residuals.png").string();
    io::write_image(pic, residual_picture(r)); // checked to the close
    return r;
}

// ---- guided capture --------------------------------------------------------------------------

PoseCheck check_pose(const io::FrameStack &frames, const patterns::PatternSet &set,
                     const BoardSpec &board, const std::vector<PoseSummary> &previous,
                     const PoseCheckParams &p) {
    PoseCheck pc;
    const ViewData v = process_view("pose", frames, set, board, p.calib);
    pc.corners = static_cast<int>(v.board.ids.size());
    pc.projector_corners = v.projector_corners;
    if (!v.rejected.empty()) {
        pc.message = v.rejected;
        return pc;
    }
    pc.found = true;
    // Pose summary: corner centre and extent, and the board normal from the homography
    // board -> image with the principal point at the image centre.
    const cv::Size sz = v.camera_size;
    cv::Point2d lo(1e9, 1e9), hi(-1e9, -1e9), sum(0, 0);
    std::vector<cv::Point2f> obj2;
    for (size_t k = 0; k < v.board.ids.size(); ++k) {
        const cv::Point2f q = v.board.image[k];
        lo = {std::min(lo.x, double(q.x)), std::min(lo.y, double(q.y))};
        hi = {std::max(hi.x, double(q.x)), std::max(hi.y, double(q.y))};
        sum += cv::Point2d(q);
        const cv::Point3f o = board_corner(board, v.board.ids[k]);
        obj2.emplace_back(o.x, o.y);
    }
    pc.pose.centre = sum / static_cast<double>(v.board.ids.size());
    pc.pose.extent_px = cv::norm(hi - lo);
    const double cx = (sz.width - 1) / 2.0, cy = (sz.height - 1) / 2.0;
    std::vector<cv::Point2f> centred;
    for (const auto &q : v.board.image)
        centred.emplace_back(static_cast<float>(q.x - cx), static_cast<float>(q.y - cy));
    cv::Mat H = cv::findHomography(obj2, centred, 0);
    double f = p.focal_px;
    if (!(f > 0) && !H.empty()) {
        // Zhang's constraints with square pixels and a known principal point: with
        // w = 1 / f^2, h1' W h2 = 0 and h1' W h1 = h2' W h2, W = diag(w, w, 1).
        const auto h = [&](int r, int c) { return H.at<double>(r, c); };
        const double b1 = h(0, 0) * h(0, 1) + h(1, 0) * h(1, 1), c1 = h(2, 0) * h(2, 1);
        const double b2 = h(0, 0) * h(0, 0) + h(1, 0) * h(1, 0) - h(0, 1) * h(0, 1) -
                          h(1, 1) * h(1, 1),
                     c2 = h(2, 0) * h(2, 0) - h(2, 1) * h(2, 1);
        const double w = -(b1 * c1 + b2 * c2) / (b1 * b1 + b2 * b2);
        if (w > 0 && std::isfinite(w))
            f = 1.0 / std::sqrt(w);
    }
    // A nearly fronto-parallel view does not show the focal length; then assume a normal lens.
    if (!(f > 0.3 * sz.width && f < 20.0 * sz.width))
        f = 1.5 * std::max(sz.width, sz.height);
    if (!H.empty()) {
        const cv::Matx33d Kinv(1 / f, 0, 0, 0, 1 / f, 0, 0, 0, 1);
        const cv::Matx33d M = Kinv * cv::Matx33d(H);
        cv::Vec3d r1(M(0, 0), M(1, 0), M(2, 0)), r2(M(0, 1), M(1, 1), M(2, 1));
        cv::Vec3d n = r1.cross(r2);
        n = n / cv::norm(n);
        if (n[2] > 0)
            n = -n;
        pc.pose.normal = n;
    }
    const double tilt = angle_deg(-pc.pose.normal, cv::Vec3d(0, 0, 1));
    const double diag = std::hypot(sz.width, sz.height);
    std::string similar;
    pc.adds_information = true;
    for (size_t i = 0; i < previous.size(); ++i) {
        const PoseSummary &q = previous[i];
        const double da = angle_deg(q.normal, pc.pose.normal);
        const double dc = cv::norm(q.centre - pc.pose.centre) / diag;
        const double ds = q.extent_px > 0 ? std::fabs(pc.pose.extent_px / q.extent_px - 1) : 1;
        if (da < p.new_angle_deg && dc < p.new_offset_frac && ds < p.new_scale_frac) {
            pc.adds_information = false;
            similar = cv::format("pose %zu (normals %.1f deg apart, centre %.0f px away, size "
                                 "%+.0f %%)",
                                 i + 1, da, dc * diag, 100 * ds);
            break;
        }
    }
    pc.message = cv::format("board found: %d corners, %d with projector coordinates, tilted %.0f "
                            "deg; ",
                            pc.corners, pc.projector_corners, tilt);
    if (pc.adds_information)
        pc.message += previous.empty() ? "first pose" : "adds a new pose";
    else
        pc.message += "too close to " + similar + ": tilt or move the board";
    return pc;
}

} // namespace fringe::calib
