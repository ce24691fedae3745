// Scene JSON reader and writer (format: host/src/render/README.md).
#include "render/scene.hpp"

#include "core/error.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

namespace fringe::render {

namespace {

using json = nlohmann::json;

[[noreturn]] void fail(const std::string &where, const std::string &what) {
    throw Error(where + ": " + what);
}

void check_keys(const json &j, const std::string &where, const std::set<std::string> &allowed) {
    for (auto it = j.begin(); it != j.end(); ++it)
        if (!allowed.count(it.key()))
            fail(where, "unknown field '" + it.key() + "'");
}

double num(const json &j, const std::string &key, const std::string &where) {
    if (!j.contains(key))
        fail(where, "missing field '" + key + "'");
    const json &v = j[key];
    if (!v.is_number())
        fail(where + "." + key, "must be a number");
    const double d = v.get<double>();
    if (!std::isfinite(d))
        fail(where + "." + key, "must be finite");
    return d;
}

double num_or(const json &j, const std::string &key, const std::string &where, double dflt) {
    return j.contains(key) ? num(j, key, where) : dflt;
}

std::vector<double> nums(const json &j, const std::string &key, const std::string &where,
                         size_t count) {
    if (!j.contains(key))
        fail(where, "missing field '" + key + "'");
    const json &v = j[key];
    const std::string w = where + "." + key;
    if (!v.is_array() || v.size() != count)
        fail(w, "must be an array of " + std::to_string(count) + " numbers");
    std::vector<double> out;
    for (const json &e : v) {
        if (!e.is_number())
            fail(w, "must be an array of " + std::to_string(count) + " numbers");
        const double d = e.get<double>();
        if (!std::isfinite(d))
            fail(w, "must hold finite numbers");
        out.push_back(d);
    }
    return out;
}

cv::Vec3d vec3(const json &j, const std::string &key, const std::string &where) {
    auto v = nums(j, key, where, 3);
    return {v[0], v[1], v[2]};
}

int integer(const json &j, const std::string &key, const std::string &where) {
    const double d = num(j, key, where);
    if (d != std::floor(d) || std::fabs(d) > 1e9)
        fail(where + "." + key, "must be an integer");
    return static_cast<int>(d);
}

// Rotation of a pose: "R" (3 rows of 3), "rvec" (Rodrigues, radians) or "rotation_deg"
// ([rx, ry, rz]: R = Rz Ry Rx); identity when none is given.
cv::Matx33d rotation(const json &p, const std::string &where) {
    int given = int(p.contains("R")) + int(p.contains("rvec")) + int(p.contains("rotation_deg"));
    if (given > 1)
        fail(where, "give only one of 'R', 'rvec', 'rotation_deg'");
    if (p.contains("R")) {
        const json &r = p["R"];
        if (!r.is_array() || r.size() != 3)
            fail(where + ".R", "must be 3 rows of 3 numbers");
        cv::Matx33d R;
        for (int i = 0; i < 3; ++i) {
            if (!r[size_t(i)].is_array() || r[size_t(i)].size() != 3)
                fail(where + ".R", "must be 3 rows of 3 numbers");
            for (int k = 0; k < 3; ++k) {
                const json &e = r[size_t(i)][size_t(k)];
                if (!e.is_number() || !std::isfinite(e.get<double>()))
                    fail(where + ".R", "must hold finite numbers");
                R(i, k) = e.get<double>();
            }
        }
        double err = cv::norm(R.t() * R - cv::Matx33d::eye(), cv::NORM_INF);
        if (err > 1e-6 || cv::determinant(R) < 0)
            fail(where + ".R", "is not a rotation matrix (orthonormal, determinant +1)");
        return R;
    }
    if (p.contains("rvec")) {
        cv::Vec3d rv = vec3(p, "rvec", where);
        cv::Matx33d R;
        cv::Rodrigues(rv, R);
        return R;
    }
    if (p.contains("rotation_deg")) {
        cv::Vec3d a = vec3(p, "rotation_deg", where) * (CV_PI / 180.0);
        const cv::Matx33d Rx(1, 0, 0, 0, std::cos(a[0]), -std::sin(a[0]), 0, std::sin(a[0]),
                             std::cos(a[0]));
        const cv::Matx33d Ry(std::cos(a[1]), 0, std::sin(a[1]), 0, 1, 0, -std::sin(a[1]), 0,
                             std::cos(a[1]));
        const cv::Matx33d Rz(std::cos(a[2]), -std::sin(a[2]), 0, std::sin(a[2]), std::cos(a[2]), 0,
                             0, 0, 1);
        return Rz * Ry * Rx;
    }
    return cv::Matx33d::eye();
}

Pose pose(const json &j, const std::string &key, const std::string &where) {
    if (!j.contains(key))
        fail(where, "missing field '" + key + "'");
    const json &p = j[key];
    const std::string w = where + "." + key;
    if (!p.is_object())
        fail(w, "must be an object with 't' and optionally 'R', 'rvec' or 'rotation_deg'");
    check_keys(p, w, {"t", "R", "rvec", "rotation_deg"});
    Pose out;
    out.t = vec3(p, "t", w);
    out.R = rotation(p, w);
    return out;
}

Material material(const json &j, const std::string &where) {
    Material m;
    if (!j.contains("material"))
        return m;
    const json &mj = j["material"];
    const std::string w = where + ".material";
    if (!mj.is_object())
        fail(w, "must be an object");
    check_keys(mj, w, {"type", "albedo", "checker", "mean_free_path_mm", "direct_fraction"});
    if (mj.contains("type")) {
        if (!mj["type"].is_string())
            fail(w + ".type", "must be \"lambertian\" or \"translucent\"");
        const std::string t = mj["type"].get<std::string>();
        if (t == "lambertian")
            m.kind = MaterialKind::Lambertian;
        else if (t == "translucent")
            m.kind = MaterialKind::Translucent;
        else
            fail(w + ".type", "unknown material '" + t + "' (lambertian, translucent)");
    }
    m.albedo = num_or(mj, "albedo", w, m.albedo);
    if (m.kind == MaterialKind::Translucent) {
        m.mean_free_path_mm = num(mj, "mean_free_path_mm", w);
        m.direct_fraction = num(mj, "direct_fraction", w);
    } else if (mj.contains("mean_free_path_mm") || mj.contains("direct_fraction")) {
        fail(w, "mean_free_path_mm and direct_fraction need \"type\": \"translucent\"");
    }
    if (mj.contains("checker")) {
        const json &c = mj["checker"];
        const std::string wc = w + ".checker";
        if (!c.is_object())
            fail(wc, "must be an object");
        check_keys(c, wc, {"square_mm", "dark_albedo", "light_albedo", "origin_mm", "squares"});
        auto t = std::make_shared<CheckerTexture>();
        t->square_mm = num(c, "square_mm", wc);
        t->dark_albedo = num_or(c, "dark_albedo", wc, t->dark_albedo);
        t->light_albedo = num_or(c, "light_albedo", wc, t->light_albedo);
        if (c.contains("origin_mm")) {
            auto o = nums(c, "origin_mm", wc, 2);
            t->origin_mm = {o[0], o[1]};
        }
        if (c.contains("squares")) {
            auto s = nums(c, "squares", wc, 2);
            if (s[0] != std::floor(s[0]) || s[1] != std::floor(s[1]) || s[0] < 0 || s[1] < 0 ||
                s[0] > 1e6 || s[1] > 1e6)
                fail(wc + ".squares", "must be two non-negative integers");
            t->squares = {int(s[0]), int(s[1])};
        }
        m.checker = t;
    }
    validate_material(m, w);
    return m;
}

std::string dir_of(const std::string &path) {
    const size_t s = path.find_last_of('/');
    return s == std::string::npos ? "." : path.substr(0, s);
}

Object object(const json &j, const std::string &w, const std::string &base_dir) {
    if (!j.is_object())
        fail(w, "must be an object");
    if (!j.contains("type") || !j["type"].is_string())
        fail(w, "missing string field 'type' (sphere, plane, rectangle, checkerboard, mesh)");
    const std::string type = j["type"].get<std::string>();
    Object o;
    o.id = j.contains("id") ? integer(j, "id", w) : 0;
    if (o.id < 0)
        fail(w + ".id", "must not be negative");
    if (j.contains("name")) {
        if (!j["name"].is_string())
            fail(w + ".name", "must be a string");
        o.name = j["name"].get<std::string>();
    }
    const std::set<std::string> common{"type", "id", "name", "material"};
    auto keys = [&](std::set<std::string> extra) {
        extra.insert(common.begin(), common.end());
        check_keys(j, w, extra);
    };
    if (type == "sphere") {
        keys({"centre", "radius"});
        Sphere s;
        s.centre = vec3(j, "centre", w);
        s.radius = num(j, "radius", w);
        if (!(s.radius > 0))
            fail(w + ".radius", "must be positive");
        o.shape = s;
    } else if (type == "plane") {
        keys({"point", "normal"});
        Plane p;
        p.point = vec3(j, "point", w);
        p.normal = vec3(j, "normal", w);
        if (!(cv::norm(p.normal) > 1e-12))
            fail(w + ".normal", "must be non-zero");
        o.shape = p;
    } else if (type == "rectangle") {
        Rectangle r;
        if (j.contains("pose") || j.contains("size")) {
            keys({"pose", "size"});
            Pose ps = pose(j, "pose", w);
            auto sz = nums(j, "size", w, 2);
            if (!(sz[0] > 0) || !(sz[1] > 0))
                fail(w + ".size", "must be positive");
            r.origin = ps.t;
            r.u_axis = cv::Vec3d(ps.R(0, 0), ps.R(1, 0), ps.R(2, 0));
            r.v_axis = cv::Vec3d(ps.R(0, 1), ps.R(1, 1), ps.R(2, 1));
            r.u_min = -sz[0] / 2;
            r.u_max = sz[0] / 2;
            r.v_min = -sz[1] / 2;
            r.v_max = sz[1] / 2;
        } else {
            keys({"origin", "u_axis", "v_axis", "u_range", "v_range"});
            r.origin = vec3(j, "origin", w);
            r.u_axis = vec3(j, "u_axis", w);
            r.v_axis = vec3(j, "v_axis", w);
            if (!(cv::norm(r.u_axis) > 1e-12) || !(cv::norm(r.v_axis) > 1e-12))
                fail(w, "u_axis and v_axis must be non-zero");
            r.u_axis = cv::normalize(r.u_axis);
            r.v_axis = cv::normalize(r.v_axis);
            if (std::fabs(r.u_axis.dot(r.v_axis)) > 1e-6)
                fail(w, "u_axis and v_axis must be orthogonal");
            auto ur = nums(j, "u_range", w, 2), vr = nums(j, "v_range", w, 2);
            if (!(ur[0] < ur[1]) || !(vr[0] < vr[1]))
                fail(w, "u_range and v_range must be [min, max] with min < max");
            r.u_min = ur[0];
            r.u_max = ur[1];
            r.v_min = vr[0];
            r.v_max = vr[1];
        }
        o.shape = r;
    } else if (type == "checkerboard") {
        keys({"inner_corners", "square_mm", "margin_mm", "dark_albedo", "light_albedo", "pose"});
        auto ic = nums(j, "inner_corners", w, 2);
        if (ic[0] != std::floor(ic[0]) || ic[1] != std::floor(ic[1]) || ic[0] < 2 || ic[1] < 2 ||
            ic[0] > 1000 || ic[1] > 1000)
            fail(w + ".inner_corners", "must be two integers >= 2");
        const double sq = num(j, "square_mm", w);
        if (!(sq > 0))
            fail(w + ".square_mm", "must be positive");
        const double margin = num_or(j, "margin_mm", w, 10.0);
        if (margin < 0)
            fail(w + ".margin_mm", "must not be negative");
        const double dark = num_or(j, "dark_albedo", w, 0.05);
        const double light = num_or(j, "light_albedo", w, 0.85);
        if (j.contains("material"))
            fail(w, "a checkerboard takes dark_albedo/light_albedo, not a material");
        if (!(dark >= 0 && dark <= 1 && light >= 0 && light <= 1))
            fail(w, "dark_albedo and light_albedo must be in [0, 1]");
        Object b = make_checkerboard(o.id, int(ic[0]), int(ic[1]), sq, pose(j, "pose", w), margin,
                                     dark, light);
        b.name = o.name.empty() ? b.name : o.name;
        validate_material(b.material, w);
        return b;
    } else if (type == "mesh") {
        keys({"ply", "vertices", "faces", "scale", "pose"});
        Mesh m;
        if (j.contains("ply")) {
            if (j.contains("vertices") || j.contains("faces"))
                fail(w, "give either 'ply' or 'vertices' and 'faces', not both");
            if (!j["ply"].is_string())
                fail(w + ".ply", "must be a string (path of the PLY file)");
            std::string file = j["ply"].get<std::string>();
            if (file.empty())
                fail(w + ".ply", "must not be empty");
            if (file[0] != '/')
                file = base_dir + "/" + file;
            try {
                m = load_ply(file);
            } catch (const Error &e) {
                fail(w + ".ply", e.what());
            }
        } else {
            if (!j.contains("vertices") || !j.contains("faces"))
                fail(w, "missing string field 'ply' (or inline 'vertices' and 'faces')");
            const json &vs = j["vertices"], &fs = j["faces"];
            if (!vs.is_array() || vs.empty())
                fail(w + ".vertices", "must be a non-empty array of [x, y, z]");
            if (!fs.is_array() || fs.empty())
                fail(w + ".faces", "must be a non-empty array of [i, j, k]");
            for (size_t i = 0; i < vs.size(); ++i) {
                const std::string wi = w + ".vertices[" + std::to_string(i) + "]";
                if (!vs[i].is_array() || vs[i].size() != 3)
                    fail(wi, "must be [x, y, z]");
                cv::Vec3d v;
                for (int k = 0; k < 3; ++k) {
                    const json &e = vs[i][size_t(k)];
                    if (!e.is_number() || !std::isfinite(e.get<double>()))
                        fail(wi, "must hold finite numbers");
                    v[k] = e.get<double>();
                }
                m.vertices.push_back(v);
            }
            for (size_t i = 0; i < fs.size(); ++i) {
                const std::string wi = w + ".faces[" + std::to_string(i) + "]";
                if (!fs[i].is_array() || fs[i].size() != 3)
                    fail(wi, "must be [i, j, k]");
                cv::Vec3i f;
                for (int k = 0; k < 3; ++k) {
                    const json &e = fs[i][size_t(k)];
                    if (!e.is_number_integer() || e.get<long long>() < 0 ||
                        e.get<long long>() >= (long long)m.vertices.size())
                        fail(wi, "indices must be integers in [0, " +
                                     std::to_string(m.vertices.size()) + ")");
                    f[k] = int(e.get<long long>());
                }
                m.faces.push_back(f);
            }
        }
        const double scale = num_or(j, "scale", w, 1.0);
        if (!(scale > 0))
            fail(w + ".scale", "must be positive");
        Pose ps;
        ps.t = {0, 0, 0};
        if (j.contains("pose"))
            ps = pose(j, "pose", w);
        for (auto &v : m.vertices)
            v = ps.R * (v * scale) + ps.t;
        m.build();
        o.shape = std::move(m);
    } else {
        fail(w + ".type",
             "unknown shape '" + type + "' (sphere, plane, rectangle, checkerboard, mesh)");
    }
    o.material = material(j, w);
    return o;
}

json vec_json(const cv::Vec3d &v) {
    return json::array({v[0], v[1], v[2]});
}

json material_json(const Material &m) {
    json j;
    j["type"] = m.kind == MaterialKind::Translucent ? "translucent" : "lambertian";
    j["albedo"] = m.albedo;
    if (m.kind == MaterialKind::Translucent) {
        j["mean_free_path_mm"] = m.mean_free_path_mm;
        j["direct_fraction"] = m.direct_fraction;
    }
    if (m.checker) {
        const CheckerTexture &c = *m.checker;
        j["checker"] = {{"square_mm", c.square_mm},
                        {"dark_albedo", c.dark_albedo},
                        {"light_albedo", c.light_albedo},
                        {"origin_mm", {c.origin_mm[0], c.origin_mm[1]}},
                        {"squares", {c.squares.width, c.squares.height}}};
    }
    return j;
}

} // namespace

Scene parse_scene(const std::string &text, const std::string &where, const std::string &base_dir) {
    json j;
    try {
        j = json::parse(text);
    } catch (const json::exception &e) {
        fail(where, std::string("invalid JSON (") + e.what() + ")");
    }
    if (!j.is_object())
        fail(where, "a scene must be a JSON object with an 'objects' array");
    check_keys(j, where, {"name", "objects"});
    Scene s;
    if (j.contains("name")) {
        if (!j["name"].is_string())
            fail(where + ": name", "must be a string");
        s.name = j["name"].get<std::string>();
    }
    if (!j.contains("objects") || !j["objects"].is_array())
        fail(where, "missing array field 'objects'");
    if (j["objects"].empty())
        fail(where, "'objects' is empty: nothing to render");
    for (size_t i = 0; i < j["objects"].size(); ++i)
        s.objects.push_back(
            object(j["objects"][i], where + ": objects[" + std::to_string(i) + "]", base_dir));
    validate_scene(s, where);
    return s;
}

Scene load_scene(const std::string &path) {
    std::ifstream in(path);
    if (!in)
        throw Error(path + ": cannot open scene file");
    std::stringstream ss;
    ss << in.rdbuf();
    return parse_scene(ss.str(), path, dir_of(path));
}

std::string scene_to_json(const Scene &scene, int indent) {
    json j;
    j["name"] = scene.name;
    j["objects"] = json::array();
    for (const Object &o : scene.objects) {
        json oj;
        oj["id"] = o.id;
        if (!o.name.empty())
            oj["name"] = o.name;
        if (const auto *s = std::get_if<Sphere>(&o.shape)) {
            oj["type"] = "sphere";
            oj["centre"] = vec_json(s->centre);
            oj["radius"] = s->radius;
        } else if (const auto *p = std::get_if<Plane>(&o.shape)) {
            oj["type"] = "plane";
            oj["point"] = vec_json(p->point);
            oj["normal"] = vec_json(p->normal);
        } else if (const auto *r = std::get_if<Rectangle>(&o.shape)) {
            oj["type"] = "rectangle";
            oj["origin"] = vec_json(r->origin);
            oj["u_axis"] = vec_json(r->u_axis);
            oj["v_axis"] = vec_json(r->v_axis);
            oj["u_range"] = {r->u_min, r->u_max};
            oj["v_range"] = {r->v_min, r->v_max};
        } else {
            const auto &m = std::get<Mesh>(o.shape);
            oj["type"] = "mesh";
            json vs = json::array(), fs = json::array();
            for (const cv::Vec3d &v : m.vertices)
                vs.push_back(vec_json(v));
            for (const cv::Vec3i &f : m.faces)
                fs.push_back({f[0], f[1], f[2]});
            oj["vertices"] = std::move(vs);
            oj["faces"] = std::move(fs);
        }
        oj["material"] = material_json(o.material);
        j["objects"].push_back(oj);
    }
    return j.dump(indent);
}

} // namespace fringe::render
