// Scene: materials, shape intersection, mesh BVH, builders, validation.
#include "render/scene.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace fringe::render {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

bool finite3(const cv::Vec3d &v) {
    return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

// Two unit vectors orthogonal to n (unit): e1 in the camera x-z plane when possible, e2 = e1 x n.
void plane_basis(const cv::Vec3d &n, cv::Vec3d &e1, cv::Vec3d &e2) {
    cv::Vec3d c = n.cross(cv::Vec3d(0, 1, 0));
    if (cv::norm(c) < 1e-9)
        c = n.cross(cv::Vec3d(0, 0, 1));
    e1 = cv::normalize(c);
    e2 = e1.cross(n);
}

bool hit_sphere(const Sphere &s, const Ray &r, double t_min, double t_max, double &t) {
    const cv::Vec3d oc = r.origin - s.centre;
    const double b = oc.dot(r.dir);
    const double c = oc.dot(oc) - s.radius * s.radius;
    const double disc = b * b - c;
    if (disc < 0)
        return false;
    const double q = std::sqrt(disc);
    double t0 = -b - q, t1 = -b + q;
    if (t0 > t_min && t0 < t_max) {
        t = t0;
        return true;
    }
    if (t1 > t_min && t1 < t_max) {
        t = t1;
        return true;
    }
    return false;
}

bool hit_plane(const cv::Vec3d &p0, const cv::Vec3d &n, const Ray &r, double t_min, double t_max,
               double &t) {
    const double den = n.dot(r.dir);
    if (std::fabs(den) < 1e-15)
        return false;
    t = n.dot(p0 - r.origin) / den;
    return t > t_min && t < t_max;
}

bool hit_rectangle(const Rectangle &q, const Ray &r, double t_min, double t_max, double &t,
                   cv::Vec2d &uv) {
    const cv::Vec3d n = q.u_axis.cross(q.v_axis);
    if (!hit_plane(q.origin, n, r, t_min, t_max, t))
        return false;
    const cv::Vec3d d = r.origin + t * r.dir - q.origin;
    const double u = d.dot(q.u_axis), v = d.dot(q.v_axis);
    if (u < q.u_min || u > q.u_max || v < q.v_min || v > q.v_max)
        return false;
    uv = {u, v};
    return true;
}

// Moller-Trumbore, both sides.
bool hit_triangle(const cv::Vec3d &a, const cv::Vec3d &b, const cv::Vec3d &c, const Ray &r,
                  double t_min, double t_max, double &t) {
    const cv::Vec3d e1 = b - a, e2 = c - a;
    const cv::Vec3d p = r.dir.cross(e2);
    const double det = e1.dot(p);
    if (std::fabs(det) < 1e-18)
        return false;
    const double inv = 1.0 / det;
    const cv::Vec3d s = r.origin - a;
    const double u = s.dot(p) * inv;
    if (u < 0 || u > 1)
        return false;
    const cv::Vec3d q = s.cross(e1);
    const double v = r.dir.dot(q) * inv;
    if (v < 0 || u + v > 1)
        return false;
    t = e2.dot(q) * inv;
    return t > t_min && t < t_max;
}

bool hit_box(const cv::Vec3d &lo, const cv::Vec3d &hi, const Ray &r, const cv::Vec3d &inv,
             double t_min, double t_max) {
    for (int k = 0; k < 3; ++k) {
        double t0 = (lo[k] - r.origin[k]) * inv[k];
        double t1 = (hi[k] - r.origin[k]) * inv[k];
        if (t0 > t1)
            std::swap(t0, t1);
        // NaN (0 * inf on a slab boundary) keeps the previous interval.
        if (t0 > t_min)
            t_min = t0;
        if (t1 < t_max)
            t_max = t1;
        if (t_max < t_min)
            return false;
    }
    return true;
}

// Nearest (or, with any_hit, any) triangle of the mesh; face index in `face`.
bool hit_mesh(const Mesh &m, const Ray &r, double t_min, double t_max, bool any_hit, double &t,
              int &face) {
    if (m.nodes.empty())
        return false;
    const cv::Vec3d inv(1.0 / r.dir[0], 1.0 / r.dir[1], 1.0 / r.dir[2]);
    int stack[128];
    int sp = 0;
    stack[sp++] = 0;
    bool found = false;
    double best = t_max;
    while (sp > 0) {
        const Mesh::Node &nd = m.nodes[static_cast<size_t>(stack[--sp])];
        if (!hit_box(nd.lo, nd.hi, r, inv, t_min, best))
            continue;
        if (nd.left < 0) {
            for (int i = nd.first; i < nd.first + nd.count; ++i) {
                const int f = m.order[static_cast<size_t>(i)];
                const cv::Vec3i &F = m.faces[static_cast<size_t>(f)];
                double tt;
                if (hit_triangle(m.vertices[static_cast<size_t>(F[0])],
                                 m.vertices[static_cast<size_t>(F[1])],
                                 m.vertices[static_cast<size_t>(F[2])], r, t_min, best, tt)) {
                    best = tt;
                    face = f;
                    found = true;
                    if (any_hit) {
                        t = best;
                        return true;
                    }
                }
            }
        } else if (sp + 2 <= 128) {
            stack[sp++] = nd.left;
            stack[sp++] = nd.right;
        }
    }
    t = best;
    return found;
}

// Shape hit with normal and surface coordinates.
bool hit_object(const Object &o, const Ray &r, double t_min, double t_max, bool any_hit, Hit &h) {
    double t = 0;
    if (const auto *s = std::get_if<Sphere>(&o.shape)) {
        if (!hit_sphere(*s, r, t_min, t_max, t))
            return false;
        h.t = t;
        if (any_hit)
            return true;
        h.point = r.origin + t * r.dir;
        h.normal = (h.point - s->centre) * (1.0 / s->radius);
        const cv::Vec3d d = h.point - s->centre;
        h.uv = {s->radius * std::atan2(d[0], -d[2]),
                s->radius * std::asin(std::clamp(d[1] / s->radius, -1.0, 1.0))};
        return true;
    }
    if (const auto *p = std::get_if<Plane>(&o.shape)) {
        const cv::Vec3d n = cv::normalize(p->normal);
        if (!hit_plane(p->point, n, r, t_min, t_max, t))
            return false;
        h.t = t;
        if (any_hit)
            return true;
        h.point = r.origin + t * r.dir;
        h.normal = n;
        cv::Vec3d e1, e2;
        plane_basis(n, e1, e2);
        const cv::Vec3d d = h.point - p->point;
        h.uv = {d.dot(e1), d.dot(e2)};
        return true;
    }
    if (const auto *q = std::get_if<Rectangle>(&o.shape)) {
        cv::Vec2d uv;
        if (!hit_rectangle(*q, r, t_min, t_max, t, uv))
            return false;
        h.t = t;
        if (any_hit)
            return true;
        h.point = r.origin + t * r.dir;
        h.normal = q->u_axis.cross(q->v_axis);
        h.uv = uv;
        return true;
    }
    const auto &m = std::get<Mesh>(o.shape);
    int face = -1;
    if (!hit_mesh(m, r, t_min, t_max, any_hit, t, face))
        return false;
    h.t = t;
    if (any_hit)
        return true;
    h.point = r.origin + t * r.dir;
    const cv::Vec3i &F = m.faces[static_cast<size_t>(face)];
    const cv::Vec3d &a = m.vertices[static_cast<size_t>(F[0])];
    const cv::Vec3d n = (m.vertices[static_cast<size_t>(F[1])] - a)
                            .cross(m.vertices[static_cast<size_t>(F[2])] - a);
    h.normal = cv::normalize(n);
    h.uv = {h.point[0], h.point[1]};
    return true;
}

void check(bool ok, const std::string &where, const std::string &what) {
    if (!ok)
        throw Error(where + ": " + what);
}

} // namespace

double albedo_at(const Material &m, cv::Vec2d uv) {
    if (!m.checker)
        return m.albedo;
    const CheckerTexture &c = *m.checker;
    const double fi = std::floor((uv[0] - c.origin_mm[0]) / c.square_mm);
    const double fj = std::floor((uv[1] - c.origin_mm[1]) / c.square_mm);
    if (c.squares.width > 0 && c.squares.height > 0 &&
        (fi < 0 || fj < 0 || fi >= c.squares.width || fj >= c.squares.height))
        return c.light_albedo;
    const long long s = static_cast<long long>(fi) + static_cast<long long>(fj);
    return (s % 2 == 0) ? c.dark_albedo : c.light_albedo;
}

void validate_material(const Material &m, const std::string &where) {
    auto unit = [](double v) { return std::isfinite(v) && v >= 0 && v <= 1; };
    check(unit(m.albedo), where,
          "material albedo must be in [0, 1], got " + std::to_string(m.albedo));
    if (m.checker) {
        const CheckerTexture &c = *m.checker;
        check(std::isfinite(c.square_mm) && c.square_mm > 0, where,
              "checker square_mm must be positive");
        check(unit(c.dark_albedo) && unit(c.light_albedo), where,
              "checker albedos must be in [0, 1]");
        check(std::isfinite(c.origin_mm[0]) && std::isfinite(c.origin_mm[1]), where,
              "checker origin_mm must be finite");
        check(c.squares.width >= 0 && c.squares.height >= 0, where,
              "checker squares must not be negative");
    }
    if (m.kind == MaterialKind::Translucent) {
        check(std::isfinite(m.mean_free_path_mm) && m.mean_free_path_mm > 0 &&
                  m.mean_free_path_mm <= 1000,
              where, "translucent mean_free_path_mm must be in (0, 1000]");
        check(unit(m.direct_fraction), where, "translucent direct_fraction must be in [0, 1]");
    }
}

void validate_scene(const Scene &scene, const std::string &where) {
    for (size_t i = 0; i < scene.objects.size(); ++i) {
        const Object &o = scene.objects[i];
        const std::string w = where + ": object " + std::to_string(i) +
                              (o.name.empty() ? "" : " '" + o.name + "'") + " (id " +
                              std::to_string(o.id) + ")";
        check(o.id >= 0, w, "id must not be negative");
        if (const auto *s = std::get_if<Sphere>(&o.shape)) {
            check(finite3(s->centre), w, "sphere centre must be finite");
            check(std::isfinite(s->radius) && s->radius > 0, w, "sphere radius must be positive");
        } else if (const auto *p = std::get_if<Plane>(&o.shape)) {
            check(finite3(p->point), w, "plane point must be finite");
            check(finite3(p->normal) && cv::norm(p->normal) > 1e-12, w,
                  "plane normal must be finite and non-zero");
        } else if (const auto *q = std::get_if<Rectangle>(&o.shape)) {
            check(finite3(q->origin) && finite3(q->u_axis) && finite3(q->v_axis), w,
                  "rectangle origin and axes must be finite");
            check(std::fabs(cv::norm(q->u_axis) - 1) < 1e-6 &&
                      std::fabs(cv::norm(q->v_axis) - 1) < 1e-6 &&
                      std::fabs(q->u_axis.dot(q->v_axis)) < 1e-6,
                  w, "rectangle u_axis and v_axis must be orthonormal");
            check(std::isfinite(q->u_min) && std::isfinite(q->u_max) && q->u_min < q->u_max &&
                      std::isfinite(q->v_min) && std::isfinite(q->v_max) && q->v_min < q->v_max,
                  w, "rectangle ranges must be finite with min < max");
        } else {
            const auto &m = std::get<Mesh>(o.shape);
            check(!m.vertices.empty() && !m.faces.empty(), w, "mesh has no triangles");
            for (const auto &v : m.vertices)
                check(finite3(v), w, "mesh vertex is not finite");
            const int nv = static_cast<int>(m.vertices.size());
            for (const auto &f : m.faces)
                for (int k = 0; k < 3; ++k)
                    check(f[k] >= 0 && f[k] < nv, w,
                          "mesh face index " + std::to_string(f[k]) + " out of range (" +
                              std::to_string(nv) + " vertices)");
        }
        validate_material(o.material, w);
    }
}

void Mesh::build() {
    nodes.clear();
    order.resize(faces.size());
    for (size_t i = 0; i < faces.size(); ++i)
        order[i] = static_cast<int>(i);
    if (faces.empty())
        return;
    std::vector<cv::Vec3d> centroid(faces.size());
    for (size_t i = 0; i < faces.size(); ++i)
        centroid[i] = (vertices[static_cast<size_t>(faces[i][0])] +
                       vertices[static_cast<size_t>(faces[i][1])] +
                       vertices[static_cast<size_t>(faces[i][2])]) *
                      (1.0 / 3.0);
    // Median split on the longest axis of the centroid bounds; leaves of up to 4 triangles.
    struct Item {
        int node, first, count, depth;
    };
    std::vector<Item> work;
    nodes.push_back({});
    work.push_back({0, 0, static_cast<int>(faces.size()), 0});
    while (!work.empty()) {
        Item it = work.back();
        work.pop_back();
        cv::Vec3d lo(kInf, kInf, kInf), hi(-kInf, -kInf, -kInf);
        cv::Vec3d clo = lo, chi = hi;
        for (int i = it.first; i < it.first + it.count; ++i) {
            const cv::Vec3i &F = faces[static_cast<size_t>(order[static_cast<size_t>(i)])];
            for (int k = 0; k < 3; ++k) {
                const cv::Vec3d &v = vertices[static_cast<size_t>(F[k])];
                for (int a = 0; a < 3; ++a) {
                    lo[a] = std::min(lo[a], v[a]);
                    hi[a] = std::max(hi[a], v[a]);
                }
            }
            const cv::Vec3d &c = centroid[static_cast<size_t>(order[static_cast<size_t>(i)])];
            for (int a = 0; a < 3; ++a) {
                clo[a] = std::min(clo[a], c[a]);
                chi[a] = std::max(chi[a], c[a]);
            }
        }
        Node &nd = nodes[static_cast<size_t>(it.node)];
        nd.lo = lo;
        nd.hi = hi;
        nd.first = it.first;
        nd.count = it.count;
        if (it.count <= 4 || it.depth >= 60)
            continue;
        int axis = 0;
        for (int a = 1; a < 3; ++a)
            if (chi[a] - clo[a] > chi[axis] - clo[axis])
                axis = a;
        const int mid = it.first + it.count / 2;
        std::nth_element(order.begin() + it.first, order.begin() + mid,
                         order.begin() + it.first + it.count, [&](int a, int b) {
                             return centroid[static_cast<size_t>(a)][axis] <
                                    centroid[static_cast<size_t>(b)][axis];
                         });
        const int left = static_cast<int>(nodes.size());
        nodes.push_back({});
        nodes.push_back({});
        Node &parent = nodes[static_cast<size_t>(it.node)];
        parent.left = left;
        parent.right = left + 1;
        parent.count = 0;
        work.push_back({left, it.first, mid - it.first, it.depth + 1});
        work.push_back({left + 1, mid, it.first + it.count - mid, it.depth + 1});
    }
}

bool intersect(const Scene &scene, const Ray &ray, double t_min, double t_max, Hit &hit) {
    bool found = false;
    double best = t_max;
    for (size_t i = 0; i < scene.objects.size(); ++i) {
        Hit h;
        if (hit_object(scene.objects[i], ray, t_min, best, false, h)) {
            best = h.t;
            hit = h;
            hit.object = static_cast<int>(i);
            found = true;
        }
    }
    return found;
}

bool occluded(const Scene &scene, const Ray &ray, double t_min, double t_max) {
    for (const Object &o : scene.objects) {
        Hit h;
        if (hit_object(o, ray, t_min, t_max, true, h))
            return true;
    }
    return false;
}

cv::Matx33d look_rotation(const cv::Vec3d &direction) {
    const cv::Vec3d z = cv::normalize(direction);
    cv::Vec3d x = cv::Vec3d(0, 1, 0).cross(z);
    if (cv::norm(x) < 1e-9)
        x = cv::Vec3d(1, 0, 0);
    x = cv::normalize(x);
    const cv::Vec3d y = z.cross(x);
    // Columns: local axes in the camera frame.
    return cv::Matx33d(x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]);
}

Object make_checkerboard(int id, int inner_cols, int inner_rows, double square_mm, const Pose &pose,
                         double margin_mm, double dark_albedo, double light_albedo) {
    if (inner_cols < 2 || inner_rows < 2)
        throw Error("checkerboard: needs at least 2 x 2 inner corners, got " +
                    std::to_string(inner_cols) + " x " + std::to_string(inner_rows));
    if (!(square_mm > 0) || !std::isfinite(square_mm))
        throw Error("checkerboard: square_mm must be positive");
    if (!(margin_mm >= 0) || !std::isfinite(margin_mm))
        throw Error("checkerboard: margin_mm must not be negative");
    if (!(dark_albedo >= 0 && dark_albedo <= 1 && light_albedo >= 0 && light_albedo <= 1))
        throw Error("checkerboard: dark_albedo and light_albedo must be in [0, 1]");
    Object o;
    o.id = id;
    o.name = "checkerboard";
    Rectangle r;
    r.origin = pose.t;
    r.u_axis = cv::Vec3d(pose.R(0, 0), pose.R(1, 0), pose.R(2, 0));
    r.v_axis = cv::Vec3d(pose.R(0, 1), pose.R(1, 1), pose.R(2, 1));
    r.u_min = -square_mm - margin_mm;
    r.u_max = inner_cols * square_mm + margin_mm;
    r.v_min = -square_mm - margin_mm;
    r.v_max = inner_rows * square_mm + margin_mm;
    o.shape = r;
    auto tex = std::make_shared<CheckerTexture>();
    tex->square_mm = square_mm;
    tex->dark_albedo = dark_albedo;
    tex->light_albedo = light_albedo;
    tex->origin_mm = {-square_mm, -square_mm};
    tex->squares = {inner_cols + 1, inner_rows + 1};
    o.material.albedo = light_albedo;
    o.material.checker = tex;
    return o;
}

std::vector<cv::Point3d> checkerboard_corners(int inner_cols, int inner_rows, double square_mm,
                                              const Pose &pose) {
    std::vector<cv::Point3d> out;
    for (int j = 0; j < inner_rows; ++j)
        for (int i = 0; i < inner_cols; ++i) {
            cv::Vec3d p = pose.t + pose.R * cv::Vec3d(i * square_mm, j * square_mm, 0);
            out.emplace_back(p[0], p[1], p[2]);
        }
    return out;
}

Scene flat_plane(double z_mm, double albedo) {
    Scene s;
    s.name = "flat-plane";
    Object o;
    o.id = 1;
    o.name = "plane";
    o.shape = Plane{{0, 0, z_mm}, {0, 0, -1}};
    o.material.albedo = albedo;
    s.objects.push_back(o);
    return s;
}

Scene tilted_plane(double z_mm, double tilt_x_deg, double tilt_y_deg, double albedo) {
    const double ax = tilt_x_deg * CV_PI / 180, ay = tilt_y_deg * CV_PI / 180;
    const cv::Matx33d Rx(1, 0, 0, 0, std::cos(ax), -std::sin(ax), 0, std::sin(ax), std::cos(ax));
    const cv::Matx33d Ry(std::cos(ay), 0, std::sin(ay), 0, 1, 0, -std::sin(ay), 0, std::cos(ay));
    Scene s = flat_plane(z_mm, albedo);
    s.name = "tilted-plane";
    std::get<Plane>(s.objects[0].shape).normal = Ry * (Rx * cv::Vec3d(0, 0, -1));
    return s;
}

} // namespace fringe::render
