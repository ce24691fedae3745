// Cloud-versus-truth evaluation.
#include "eval/evaluate.hpp"

#include "core/error.hpp"
#include "core/json_text.hpp"
#include "render/renderer.hpp"

#include <nlohmann/json.hpp>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <sys/stat.h>

namespace fringe::eval {

namespace {

int scalar_size(const std::string &t) {
    if (t == "char" || t == "uchar" || t == "int8" || t == "uint8")
        return 1;
    if (t == "short" || t == "ushort" || t == "int16" || t == "uint16")
        return 2;
    if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" ||
        t == "float32")
        return 4;
    if (t == "double" || t == "float64")
        return 8;
    return 0;
}

} // namespace

std::vector<cv::Point3f> read_ply_points(const std::string &path) {
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0)
        throw Error(path + ": cannot open (" + std::strerror(errno) + ")");
    if (!S_ISREG(st.st_mode))
        throw Error(path + ": not a regular file (a PLY cloud must be a file)");
    std::ifstream in(path, std::ios::binary);
    if (!in)
        throw Error(path + ": cannot open");
    std::string line;
    if (!std::getline(in, line) || line.rfind("ply", 0) != 0)
        throw Error(path + ": not a PLY file (no 'ply' magic)");
    std::string format;
    long long vertices = -1;
    bool in_vertex = false, before_vertex = true;
    std::vector<std::pair<std::string, std::string>> props; // (type, name) of the vertex element
    long skip_bytes_before = 0; // elements before "vertex" are not supported (rare)
    while (std::getline(in, line)) {
        if (!line.empty() && line.back() == '\r')
            line.pop_back();
        std::istringstream ls(line);
        std::string word;
        ls >> word;
        if (word == "format") {
            ls >> format;
        } else if (word == "element") {
            std::string name;
            long long n = -1;
            if (!(ls >> name >> n) || n < 0)
                throw Error(path + ": bad element line '" + line + "'");
            if (name == "vertex") {
                vertices = n;
                in_vertex = true;
                before_vertex = false;
            } else {
                if (before_vertex)
                    skip_bytes_before = -1;
                in_vertex = false;
            }
        } else if (word == "property" && in_vertex) {
            std::string type, name;
            ls >> type;
            if (type == "list")
                throw Error(path + ": list property in the vertex element is not supported");
            ls >> name;
            props.emplace_back(type, name);
        } else if (word == "end_header") {
            break;
        }
    }
    if (vertices < 0)
        throw Error(path + ": no vertex element");
    if (skip_bytes_before < 0)
        throw Error(path + ": elements before 'vertex' are not supported");
    if (props.size() < 3 || props[0].second != "x" || props[1].second != "y" ||
        props[2].second != "z")
        throw Error(path + ": the vertex element must start with x y z");
    // The header's count is bounded by the bytes that follow it before anything is allocated:
    // a binary vertex takes its record size, an ASCII one at least two bytes per property.
    const std::streamoff body_start = in.tellg();
    const long long body = body_start < 0 ? 0 : static_cast<long long>(st.st_size) - body_start;
    long long stride_min = 0;
    if (format == "ascii") {
        stride_min = 2 * static_cast<long long>(props.size());
    } else {
        for (auto &p : props)
            stride_min += scalar_size(p.first);
    }
    if (stride_min > 0 && vertices > (body + 1) / stride_min)
        throw Error(path + ": the header claims " + std::to_string(vertices) + " vertices (" +
                    (format == "ascii" ? "at least " : "") + std::to_string(stride_min) +
                    " bytes each) but the file holds " + std::to_string(body) +
                    " bytes after the header");
    std::vector<cv::Point3f> pts;
    pts.reserve(static_cast<size_t>(vertices));
    if (format == "ascii") {
        for (long long i = 0; i < vertices; i++) {
            if (!std::getline(in, line))
                throw Error(path + ": truncated: " + std::to_string(i) + " of " +
                            std::to_string(vertices) + " vertices");
            std::istringstream ls(line);
            double x, y, z;
            if (!(ls >> x >> y >> z))
                throw Error(path + ": bad vertex line " + std::to_string(i));
            pts.emplace_back(float(x), float(y), float(z));
        }
        return pts;
    }
    if (format != "binary_little_endian")
        throw Error(path + ": unsupported PLY format '" + format + "'");
    int stride = 0;
    std::vector<int> offset;
    for (auto &p : props) {
        int s = scalar_size(p.first);
        if (!s)
            throw Error(path + ": unknown property type '" + p.first + "'");
        offset.push_back(stride);
        stride += s;
    }
    for (int k = 0; k < 3; k++)
        if (props[k].first != "float" && props[k].first != "float32" &&
            props[k].first != "double" && props[k].first != "float64")
            throw Error(path + ": x y z must be float or double");
    std::vector<char> rec(static_cast<size_t>(stride));
    for (long long i = 0; i < vertices; i++) {
        if (!in.read(rec.data(), stride))
            throw Error(path + ": truncated: " + std::to_string(i) + " of " +
                        std::to_string(vertices) + " vertices");
        float v[3];
        for (int k = 0; k < 3; k++) {
            if (scalar_size(props[k].first) == 4) {
                std::memcpy(&v[k], rec.data() + offset[k], 4);
            } else {
                double d;
                std::memcpy(&d, rec.data() + offset[k], 8);
                v[k] = float(d);
            }
        }
        pts.emplace_back(v[0], v[1], v[2]);
    }
    return pts;
}

SphereFit fit_sphere(const std::vector<cv::Point3d> &pts) {
    SphereFit f;
    if (pts.size() < 4)
        return f;
    // Algebraic: x^2 + y^2 + z^2 = 2 a x + 2 b y + 2 c z + d.
    cv::Mat A(int(pts.size()), 4, CV_64F), b(int(pts.size()), 1, CV_64F);
    for (size_t i = 0; i < pts.size(); i++) {
        const auto &p = pts[i];
        A.at<double>(int(i), 0) = 2 * p.x;
        A.at<double>(int(i), 1) = 2 * p.y;
        A.at<double>(int(i), 2) = 2 * p.z;
        A.at<double>(int(i), 3) = 1;
        b.at<double>(int(i)) = p.dot(p);
    }
    cv::Mat s;
    if (!cv::solve(A, b, s, cv::DECOMP_SVD))
        return f;
    cv::Point3d c(s.at<double>(0), s.at<double>(1), s.at<double>(2));
    double r2 = s.at<double>(3) + c.dot(c);
    if (!(r2 > 0))
        return f;
    double r = std::sqrt(r2);
    // Gauss-Newton on the geometric residuals |p - c| - r.
    for (int it = 0; it < 20; it++) {
        cv::Matx44d JtJ = cv::Matx44d::zeros();
        cv::Vec4d Jtr(0, 0, 0, 0);
        for (const auto &p : pts) {
            cv::Point3d d = p - c;
            double n = std::sqrt(d.dot(d));
            if (n < 1e-12)
                continue;
            double res = n - r;
            cv::Vec4d J(-d.x / n, -d.y / n, -d.z / n, -1);
            JtJ += J * J.t();
            Jtr += J * res;
        }
        cv::Vec4d delta;
        if (!cv::solve(JtJ, -Jtr, delta, cv::DECOMP_CHOLESKY))
            break;
        c += cv::Point3d(delta[0], delta[1], delta[2]);
        r += delta[3];
        if (cv::norm(delta) < 1e-10)
            break;
    }
    double ss = 0;
    for (const auto &p : pts) {
        cv::Point3d d = p - c;
        double res = std::sqrt(d.dot(d)) - r;
        ss += res * res;
    }
    f.centre = c;
    f.radius = r;
    f.rms = std::sqrt(ss / double(pts.size()));
    f.ok = std::isfinite(r) && r > 0;
    return f;
}

namespace {

const char *shape_name(const render::Shape &s) {
    switch (s.index()) {
        case 0:
            return "sphere";
        case 1:
            return "plane";
        case 2:
            return "rectangle";
        default:
            return "mesh";
    }
}

} // namespace

Report evaluate(const std::vector<cv::Point3f> &points, const render::Scene &scene_in,
                const geometry::Calibration &calib, double outlier_mm) {
    render::Scene scene = scene_in;
    for (auto &o : scene.objects)
        if (auto *m = std::get_if<render::Mesh>(&o.shape))
            m->build();
    Report rep;
    rep.points = points.size();
    rep.outlier_mm = outlier_mm;

    // Pixels that see each object, lit, away from edges: the renderer's truth at one ray per pixel.
    render::RenderOptions opt;
    opt.supersample = 1;
    opt.noise_sigma = 0;
    render::Renderer truth_renderer(scene, calib, opt);
    const auto &truth = truth_renderer.truth();

    struct Acc {
        size_t n = 0;
        double sum = 0, sum2 = 0, max_abs = 0;
        std::vector<cv::Point3d> pts;
        std::set<int> pixels_hit;
        size_t pixels = 0;
    };
    std::vector<Acc> acc(scene.objects.size());
    for (int v = 0; v < truth.object_id.rows; v++)
        for (int u = 0; u < truth.object_id.cols; u++) {
            int id = truth.object_id.at<int>(v, u);
            if (id < 0 || !truth.lit.at<uchar>(v, u) || !truth.uniform.at<uchar>(v, u))
                continue;
            for (size_t k = 0; k < scene.objects.size(); k++)
                if (scene.objects[k].id == id) {
                    acc[k].pixels++;
                    break;
                }
        }

    const int W = calib.camera.width, H = calib.camera.height;
    for (const auto &pf : points) {
        cv::Point3d p(pf.x, pf.y, pf.z);
        double len = std::sqrt(p.dot(p));
        if (!(len > 0) || !std::isfinite(len)) {
            rep.unmatched++;
            continue;
        }
        render::Ray ray{cv::Vec3d(0, 0, 0), cv::Vec3d(p.x / len, p.y / len, p.z / len)};
        render::Hit hit;
        if (!render::intersect(scene, ray, 1e-6, 1e9, hit) || hit.object < 0) {
            rep.unmatched++;
            continue;
        }
        const auto &obj = scene.objects[size_t(hit.object)];
        double signed_mm;
        if (const auto *s = std::get_if<render::Sphere>(&obj.shape)) {
            cv::Point3d d = p - cv::Point3d(s->centre[0], s->centre[1], s->centre[2]);
            signed_mm = std::sqrt(d.dot(d)) - s->radius;
        } else {
            double cosang = std::abs(ray.dir.dot(hit.normal));
            signed_mm = (hit.t - len) * cosang;
        }
        Acc &a = acc[size_t(hit.object)];
        a.n++;
        a.sum += signed_mm;
        a.sum2 += signed_mm * signed_mm;
        a.max_abs = std::max(a.max_abs, std::abs(signed_mm));
        if (std::abs(signed_mm) > outlier_mm)
            rep.outliers++;
        a.pts.push_back(p);
        cv::Point2d px = geometry::project_point(calib.camera, p);
        int u = int(std::lround(px.x)), v = int(std::lround(px.y));
        if (u >= 0 && v >= 0 && u < W && v < H)
            a.pixels_hit.insert(v * W + u);
    }
    for (size_t k = 0; k < scene.objects.size(); k++) {
        const auto &obj = scene.objects[k];
        const Acc &a = acc[k];
        ObjectStats st;
        st.id = obj.id;
        st.name = obj.name;
        st.shape = shape_name(obj.shape);
        st.points = a.n;
        if (a.n) {
            st.mean_signed_mm = a.sum / double(a.n);
            st.rms_mm = std::sqrt(a.sum2 / double(a.n));
            st.max_abs_mm = a.max_abs;
        }
        st.pixels = a.pixels;
        // Only pixels that the truth counts (lit, uniform) contribute to completeness.
        size_t hit_ok = 0;
        for (int idx : a.pixels_hit) {
            int v = idx / W, u = idx % W;
            if (truth.object_id.at<int>(v, u) == obj.id && truth.lit.at<uchar>(v, u) &&
                truth.uniform.at<uchar>(v, u))
                hit_ok++;
        }
        st.pixels_hit = hit_ok;
        st.completeness = a.pixels ? double(hit_ok) / double(a.pixels) : 0.0;
        if (const auto *s = std::get_if<render::Sphere>(&obj.shape)) {
            st.true_diameter_mm = 2 * s->radius;
            SphereFit f = fit_sphere(a.pts);
            if (f.ok)
                st.fitted_diameter_mm = 2 * f.radius;
        }
        rep.objects.push_back(st);
    }
    return rep;
}

std::string report_json(const Report &r) {
    nlohmann::json j;
    j["points"] = r.points;
    j["unmatched"] = r.unmatched;
    j["outliers"] = r.outliers;
    j["outlier_mm"] = r.outlier_mm;
    for (const auto &o : r.objects) {
        nlohmann::json k;
        k["id"] = o.id;
        k["name"] = o.name;
        k["shape"] = o.shape;
        k["points"] = o.points;
        k["mean_signed_mm"] = o.mean_signed_mm;
        k["rms_mm"] = o.rms_mm;
        k["max_abs_mm"] = o.max_abs_mm;
        k["pixels"] = o.pixels;
        k["pixels_hit"] = o.pixels_hit;
        k["completeness"] = o.completeness;
        if (o.shape == "sphere") {
            k["true_diameter_mm"] = o.true_diameter_mm;
            k["fitted_diameter_mm"] = o.fitted_diameter_mm;
        }
        j["objects"].push_back(k);
    }
    return json_text(j, 2) + "\n";
}

std::string report_text(const Report &r) {
    std::ostringstream s;
    s.setf(std::ios::fixed);
    s.precision(4);
    s << r.points << " points, " << r.unmatched << " off every object, " << r.outliers
      << " further than " << r.outlier_mm << " mm from the truth\n";
    for (const auto &o : r.objects) {
        s << "  " << o.shape << " id " << o.id << (o.name.empty() ? "" : " (" + o.name + ")")
          << ": " << o.points << " points, signed mean " << o.mean_signed_mm << " mm, RMS "
          << o.rms_mm << " mm, max " << o.max_abs_mm << " mm, completeness "
          << 100.0 * o.completeness << " %";
        if (o.shape == "sphere" && o.fitted_diameter_mm > 0)
            s << ", diameter " << o.fitted_diameter_mm << " mm (true " << o.true_diameter_mm << ")";
        s << "\n";
    }
    return s.str();
}

} // namespace fringe::eval
