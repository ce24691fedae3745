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
struct CheckerTexture {
    double square_mm = 10.0;    // side of one square
    double dark_albedo = 0.05;  // squares with (floor(u/s) + floor(v/s)) odd
    double light_albedo = 0.85; // squares with an even sum (the square at u, v in [0, s) is light)
    cv::Vec2d origin_mm{0, 0};  // (u, v) of a square corner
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
// hit point's x and y in the mesh frame. A bounding-volume hierarchy is built by `build()`.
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

// Reads a PLY triangle mesh (ASCII or binary little endian; vertex x y z as float or double,
// faces as vertex_indices / vertex_index lists, polygons fanned into triangles). Throws
// fringe::Error naming the file and what is wrong.
Mesh load_ply(const std::string &path);

// Scene from a JSON file / text (format in README.md); paths of PLY meshes are relative to the
// directory of the JSON file. Throws fringe::Error naming the file and the field.
Scene load_scene(const std::string &path);
Scene parse_scene(const std::string &json_text, const std::string &where,
                  const std::string &base_dir = ".");
// The scene as JSON text (meshes by vertex/face count and bounds, not their data); the format
// load_scene reads for every shape except meshes.
std::string scene_to_json(const Scene &scene, int indent = 2);

} // namespace fringe::render
