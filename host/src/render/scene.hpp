// Scene description of the virtual scanner: shapes with materials and ids, in the camera frame
// (millimetres, x right, y down, z forward, like the camera of geometry::Calibration).
// A scene is built in code or loaded from JSON (format: host/src/render/README.md).
#pragma once

#include <opencv2/core.hpp>

#include <memory>
#include <string>
#include <variant>
#include <vector>

namespace fringe::render {

// ---- Materials ---------------------------------------------------------------------------------

// Albedo texture over a shape's surface coordinates (u, v) in millimetres (see each shape).
// Square (I, J) = (floor((u - origin.u) / s), floor((v - origin.v) / s)) is dark when I + J is
// even (so square (0, 0) is dark), light otherwise. With `squares` > 0 only squares with
// 0 <= I < squares.width and 0 <= J < squares.height are printed; the rest is the light margin.
struct CheckerTexture {
    double square_mm = 10.0;
    double dark_albedo = 0.05;
    double light_albedo = 0.85;
    cv::Vec2d origin_mm{0, 0}; // (u, v) of the outer corner of square (0, 0)
    cv::Size squares{0, 0};    // printed squares (0 x 0: unbounded)
};

enum class MaterialKind {
    Lambertian, // opaque diffuse reflector
    Translucent // diffuse surface reflection plus a volumetric tail below the surface
};

struct Material {
    MaterialKind kind = MaterialKind::Lambertian;
    double albedo = 0.8;                     // diffuse reflectance in [0, 1] (used when untextured)
    std::shared_ptr<CheckerTexture> checker; // optional albedo texture (overrides `albedo`)

    // Translucent only. Light that enters the surface travels a mean free path `mean_free_path_mm`
    // (exponential in depth along the camera ray) and re-emerges blurred laterally, with a
    // blur that grows with depth; `direct_fraction` of the reflected light is the direct
    // surface reflection, the rest is the tail.
    double mean_free_path_mm = 1.0;
    double direct_fraction = 1.0;
};

// Albedo of a material at surface coordinates (u, v) in mm.
double albedo_at(const Material &m, cv::Vec2d uv);
// Throws fringe::Error (prefixed with `where`) for an impossible material (albedo outside [0, 1],
// non-positive square or mean free path, direct fraction outside [0, 1], non-finite values).
void validate_material(const Material &m, const std::string &where);

// ---- Shapes ------------------------------------------------------------------------------------

struct Sphere {
    cv::Vec3d centre{0, 0, 300};
    double radius = 10.0;
    // Surface coordinates: (u, v) = (longitude, latitude) arc length in mm.
};

// Infinite plane {X : n . (X - point) = 0}. Surface coordinates: projections of X - point on two
// unit vectors orthogonal to n (the first one in the camera x-z plane when possible).
struct Plane {
    cv::Vec3d point{0, 0, 300};
    cv::Vec3d normal{0, 0, -1}; // any length > 0; normalised when used
};

// Bounded rectangle: origin + u * u_axis + v * v_axis for u in [u_min, u_max], v in [v_min, v_max]
// (mm); u_axis and v_axis are orthonormal; surface coordinates are (u, v).
// A tilted plane patch is a rectangle with tilted axes; an infinite plane is `Plane`.
struct Rectangle {
    cv::Vec3d origin{0, 0, 300};
    cv::Vec3d u_axis{1, 0, 0};
    cv::Vec3d v_axis{0, 1, 0};
    double u_min = -50, u_max = 50;
    double v_min = -50, v_max = 50;
};

// Triangle mesh (counter-clockwise or not: both sides are visible). Surface coordinates are the
// hit point's camera-frame x and y. A bounding-volume hierarchy is built by `build()`.
struct Mesh {
    std::vector<cv::Vec3d> vertices;
    std::vector<cv::Vec3i> faces;
    // Internal acceleration structure (filled by build(); built lazily by the renderer).
    struct Node {
        cv::Vec3d lo, hi;
        int left = -1, right = -1; // children (internal node) or -1 (leaf)
        int first = 0, count = 0;  // leaf: range in `order`
    };
    std::vector<Node> nodes;
    std::vector<int> order;
    void build();
};

using Shape = std::variant<Sphere, Plane, Rectangle, Mesh>;

struct Object {
    int id = 0;       // reported in the ground truth; need not be unique, >= 0
    std::string name; // free text (kept in truth.json)
    Shape shape;
    Material material;
};

struct Scene {
    std::vector<Object> objects;
    std::string name;
};

// Throws fringe::Error (prefixed with `where`) naming the object (index, id) and the field that
// is impossible: non-positive radius, zero normal, axes not orthonormal, empty ranges, mesh
// indices out of range, non-finite values, negative id, bad material.
void validate_scene(const Scene &scene, const std::string &where);

// ---- Ray casting -------------------------------------------------------------------------------

struct Ray {
    cv::Vec3d origin;
    cv::Vec3d dir; // unit length
};

struct Hit {
    double t = 0;     // distance along the ray (mm)
    cv::Vec3d point;  // hit point
    cv::Vec3d normal; // unit geometric normal (either side)
    cv::Vec2d uv;     // surface coordinates (mm)
    int object = -1;  // index into Scene::objects
};

// Nearest hit with t in (t_min, t_max). Meshes must have been built (Mesh::build).
bool intersect(const Scene &scene, const Ray &ray, double t_min, double t_max, Hit &hit);
// Whether anything lies on the ray with t in (t_min, t_max).
bool occluded(const Scene &scene, const Ray &ray, double t_min, double t_max);

// ---- Builders ----------------------------------------------------------------------------------

// Pose of a board: columns of R are the board's x, y and normal axes in the camera frame; t is the
// board origin in the camera frame (mm).
struct Pose {
    cv::Matx33d R = cv::Matx33d::eye();
    cv::Vec3d t{0, 0, 300};
};

// Rotation that turns +z of a local frame toward `direction` (camera frame), keeping the local
// x axis as close as possible to camera x.
cv::Matx33d look_rotation(const cv::Vec3d &direction);

// A printed checkerboard of `inner_cols` x `inner_rows` inner corners (what
// cv::findChessboardCorners is given), squares of `square_mm`, on a white margin of `margin_mm`
// around the squares. The board origin is the first inner corner; inner corner (i, j) is at
// pose.t + pose.R * (i * square_mm, j * square_mm, 0) (i along columns, j along rows).
// Squares with (column + row) even, counted from the top-left square, are dark.
Object make_checkerboard(int id, int inner_cols, int inner_rows, double square_mm, const Pose &pose,
                         double margin_mm = 10.0, double dark_albedo = 0.05,
                         double light_albedo = 0.85);
// Inner corners of a board made by make_checkerboard, in the camera frame, row-major
// (j outer, i inner: the order cv::findChessboardCorners reports for a board seen upright).
std::vector<cv::Point3d> checkerboard_corners(int inner_cols, int inner_rows, double square_mm,
                                              const Pose &pose);

// A plane z = `z_mm` facing the camera (id 1).
Scene flat_plane(double z_mm, double albedo = 0.7);
// A plane through (0, 0, z_mm) turned by `tilt_x_deg` about the camera x axis, then `tilt_y_deg`
// about the camera y axis (id 1).
Scene tilted_plane(double z_mm, double tilt_x_deg, double tilt_y_deg, double albedo = 0.7);

// Reads a PLY triangle mesh (ASCII or binary little endian; vertex x y z as float or double,
// faces as vertex_indices / vertex_index lists, polygons fanned into triangles). Throws
// fringe::Error naming the file and what is wrong.
Mesh load_ply(const std::string &path);

// Scene from a JSON file / text (format in README.md); paths of PLY meshes are relative to the
// directory of the JSON file. Throws fringe::Error naming the file and the field.
Scene load_scene(const std::string &path);
Scene parse_scene(const std::string &json_text, const std::string &where,
                  const std::string &base_dir = ".");
// The scene as JSON text in the format load_scene reads (meshes inline, already posed), so the
// ground truth of a render (truth.json) is self-contained.
std::string scene_to_json(const Scene &scene, int indent = 2);

} // namespace fringe::render
