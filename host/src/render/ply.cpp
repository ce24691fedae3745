// PLY triangle mesh reader (ASCII and binary little endian).
#include "render/scene.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>

#include <sys/stat.h>

namespace fringe::render {

namespace {

enum class PType { I8, U8, I16, U16, I32, U32, F32, F64 };

bool parse_type(const std::string &s, PType &t) {
    static const struct {
        const char *name;
        PType type;
    } names[] = {{"char", PType::I8},    {"int8", PType::I8},     {"uchar", PType::U8},
                 {"uint8", PType::U8},   {"short", PType::I16},   {"int16", PType::I16},
                 {"ushort", PType::U16}, {"uint16", PType::U16},  {"int", PType::I32},
                 {"int32", PType::I32},  {"uint", PType::U32},    {"uint32", PType::U32},
                 {"float", PType::F32},  {"float32", PType::F32}, {"double", PType::F64},
                 {"float64", PType::F64}};
    for (const auto &n : names)
        if (s == n.name) {
            t = n.type;
            return true;
        }
    return false;
}

size_t type_size(PType t) {
    switch (t) {
        case PType::I8:
        case PType::U8:
            return 1;
        case PType::I16:
        case PType::U16:
            return 2;
        case PType::I32:
        case PType::U32:
        case PType::F32:
            return 4;
        case PType::F64:
            return 8;
    }
    return 1;
}

struct Property {
    std::string name;
    bool is_list = false;
    PType count_type = PType::U8;
    PType type = PType::F32;
};

struct Element {
    std::string name;
    long long count = 0;
    std::vector<Property> props;
};

// Sequential value reader over the body, ASCII or binary little endian.
class Body {
  public:
    Body(std::istream &in, bool binary, const std::string &path)
        : in_(in), binary_(binary), path_(path) {}

    double read(PType t, const char *what) {
        if (!binary_) {
            std::string tok;
            if (!(in_ >> tok))
                throw Error(path_ + ": unexpected end of file reading " + what);
            char *end = nullptr;
            double v = std::strtod(tok.c_str(), &end);
            if (end == tok.c_str() || *end != '\0')
                throw Error(path_ + ": bad number '" + tok + "' reading " + what);
            return v;
        }
        unsigned char b[8];
        const size_t n = type_size(t);
        if (!in_.read(reinterpret_cast<char *>(b), static_cast<std::streamsize>(n)))
            throw Error(path_ + ": unexpected end of file reading " + what);
        // Little endian on any host.
        std::uint64_t u = 0;
        for (size_t i = 0; i < n; ++i)
            u |= std::uint64_t(b[i]) << (8 * i);
        switch (t) {
            case PType::I8:
                return double(std::int8_t(u));
            case PType::U8:
                return double(std::uint8_t(u));
            case PType::I16:
                return double(std::int16_t(u));
            case PType::U16:
                return double(std::uint16_t(u));
            case PType::I32:
                return double(std::int32_t(std::uint32_t(u)));
            case PType::U32:
                return double(std::uint32_t(u));
            case PType::F32: {
                std::uint32_t w = std::uint32_t(u);
                float f;
                std::memcpy(&f, &w, 4);
                return double(f);
            }
            case PType::F64: {
                double d;
                std::memcpy(&d, &u, 8);
                return d;
            }
        }
        return 0;
    }

  private:
    std::istream &in_;
    bool binary_;
    std::string path_;
};

} // namespace

Mesh load_ply(const std::string &path) {
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0)
        throw Error(path + ": cannot open PLY file (" + std::strerror(errno) + ")");
    if (!S_ISREG(st.st_mode))
        throw Error(path + ": not a regular file (a PLY mesh must be a file)");
    std::ifstream in(path, std::ios::binary);
    if (!in)
        throw Error(path + ": cannot open PLY file");
    std::string line;
    if (!std::getline(in, line) || (line != "ply" && line != "ply\r"))
        throw Error(path + ": not a PLY file (first line is not 'ply')");
    bool binary = false, have_format = false;
    std::vector<Element> elements;
    int line_no = 1;
    for (;;) {
        if (!std::getline(in, line))
            throw Error(path + ": header has no end_header line");
        ++line_no;
        if (!line.empty() && line.back() == '\r')
            line.pop_back();
        std::istringstream ls(line);
        std::string kw;
        ls >> kw;
        const std::string at = path + ": header line " + std::to_string(line_no);
        if (kw.empty() || kw == "comment" || kw == "obj_info")
            continue;
        if (kw == "end_header")
            break;
        if (kw == "format") {
            std::string f, v;
            ls >> f >> v;
            if (f == "ascii")
                binary = false;
            else if (f == "binary_little_endian")
                binary = true;
            else if (f == "binary_big_endian")
                throw Error(at + ": binary_big_endian PLY is not supported");
            else
                throw Error(at + ": unknown format '" + f + "'");
            have_format = true;
        } else if (kw == "element") {
            Element e;
            if (!(ls >> e.name >> e.count) || e.count < 0 || e.count > 200000000)
                throw Error(at + ": bad element line '" + line + "'");
            elements.push_back(e);
        } else if (kw == "property") {
            if (elements.empty())
                throw Error(at + ": property before any element");
            Property p;
            std::string t;
            ls >> t;
            if (t == "list") {
                std::string ct, it;
                ls >> ct >> it >> p.name;
                p.is_list = true;
                if (!parse_type(ct, p.count_type) || !parse_type(it, p.type) || p.name.empty())
                    throw Error(at + ": bad list property '" + line + "'");
            } else {
                ls >> p.name;
                if (!parse_type(t, p.type) || p.name.empty())
                    throw Error(at + ": bad property '" + line + "'");
            }
            elements.back().props.push_back(p);
        } else {
            throw Error(at + ": unknown header keyword '" + kw + "'");
        }
    }
    if (!have_format)
        throw Error(path + ": header has no format line");
    // The header's counts are bounded by the bytes that follow it: each record takes at least its
    // fixed-size properties and list counts (binary) or two bytes per property (ASCII).
    const std::streamoff body_start = in.tellg();
    const long double body_bytes =
        body_start < 0 ? 0.0L : static_cast<long double>(st.st_size - body_start);
    long double least = 0;
    for (const Element &e : elements) {
        long double record = 0;
        for (const Property &p : e.props)
            record += binary
                          ? static_cast<long double>(type_size(p.is_list ? p.count_type : p.type))
                          : 2.0L;
        least += record * static_cast<long double>(e.count);
        if (least > body_bytes + 1)
            throw Error(path + ": the header claims " + std::to_string(e.count) + " " + e.name +
                        " records, more than the " +
                        std::to_string(static_cast<long long>(body_bytes)) +
                        " bytes after the header can hold");
    }

    Mesh mesh;
    Body body(in, binary, path);
    bool have_vertices = false, have_faces = false;
    for (const Element &e : elements) {
        if (e.name == "vertex") {
            int ix = -1, iy = -1, iz = -1;
            for (size_t i = 0; i < e.props.size(); ++i) {
                const Property &p = e.props[i];
                if (p.is_list)
                    continue;
                if (p.name == "x")
                    ix = int(i);
                if (p.name == "y")
                    iy = int(i);
                if (p.name == "z")
                    iz = int(i);
            }
            if (ix < 0 || iy < 0 || iz < 0)
                throw Error(path + ": vertex element lacks x, y or z");
            have_vertices = true;
            // The header's count is not trusted for allocation: a truncated file fails on reading.
            mesh.vertices.reserve(static_cast<size_t>(std::min<long long>(e.count, 1 << 20)));
            for (long long k = 0; k < e.count; ++k) {
                double v[3] = {0, 0, 0};
                for (size_t i = 0; i < e.props.size(); ++i) {
                    const Property &p = e.props[i];
                    if (p.is_list) {
                        const double n = body.read(p.count_type, "vertex list count");
                        for (long long j = 0; j < (long long)n; ++j)
                            body.read(p.type, "vertex list");
                        continue;
                    }
                    const double val = body.read(p.type, "vertex");
                    if (int(i) == ix)
                        v[0] = val;
                    else if (int(i) == iy)
                        v[1] = val;
                    else if (int(i) == iz)
                        v[2] = val;
                }
                if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]))
                    throw Error(path + ": vertex " + std::to_string(k) + " is not finite");
                mesh.vertices.emplace_back(v[0], v[1], v[2]);
            }
        } else if (e.name == "face") {
            int il = -1;
            for (size_t i = 0; i < e.props.size(); ++i)
                if (e.props[i].is_list &&
                    (e.props[i].name == "vertex_indices" || e.props[i].name == "vertex_index"))
                    il = int(i);
            if (il < 0)
                throw Error(path + ": face element lacks a vertex_indices list");
            have_faces = true;
            for (long long k = 0; k < e.count; ++k) {
                for (size_t i = 0; i < e.props.size(); ++i) {
                    const Property &p = e.props[i];
                    if (!p.is_list) {
                        body.read(p.type, "face");
                        continue;
                    }
                    const double n = body.read(p.count_type, "face vertex count");
                    if (n < 0 || n > 1000 || n != std::floor(n))
                        throw Error(path + ": face " + std::to_string(k) + " has a bad count");
                    std::vector<int> idx;
                    for (int j = 0; j < int(n); ++j) {
                        const double v = body.read(p.type, "face index");
                        if (int(i) == il) {
                            if (v < 0 || v != std::floor(v) || v >= double(mesh.vertices.size()))
                                throw Error(path + ": face " + std::to_string(k) + " index " +
                                            std::to_string((long long)v) + " out of range (" +
                                            std::to_string(mesh.vertices.size()) +
                                            " vertices read before the faces)");
                            idx.push_back(int(v));
                        }
                    }
                    if (int(i) != il)
                        continue;
                    if (idx.size() < 3)
                        throw Error(path + ": face " + std::to_string(k) +
                                    " has fewer than 3 vertices");
                    for (size_t j = 1; j + 1 < idx.size(); ++j)
                        mesh.faces.emplace_back(idx[0], idx[j], idx[j + 1]);
                }
            }
        } else {
            // Skip other elements value by value.
            for (long long k = 0; k < e.count; ++k)
                for (const Property &p : e.props) {
                    if (p.is_list) {
                        const double n = body.read(p.count_type, e.name.c_str());
                        if (n < 0 || n > 1e6)
                            throw Error(path + ": element '" + e.name + "' has a bad list count");
                        for (long long j = 0; j < (long long)n; ++j)
                            body.read(p.type, e.name.c_str());
                    } else {
                        body.read(p.type, e.name.c_str());
                    }
                }
        }
    }
    if (!have_vertices || mesh.vertices.empty())
        throw Error(path + ": no vertices");
    if (!have_faces || mesh.faces.empty())
        throw Error(path + ": no faces (a point cloud is not a mesh)");
    mesh.build();
    return mesh;
}

} // namespace fringe::render
