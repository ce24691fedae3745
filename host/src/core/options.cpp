// Command-line values (options.hpp).
#include "core/options.hpp"

#include "core/error.hpp"

#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>

namespace fringe::options {

namespace {
std::string shown(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", v);
    return buf;
}
bool read_number(const std::string &text, double &v) {
    char *end = nullptr;
    errno = 0;
    v = std::strtod(text.c_str(), &end);
    return !text.empty() && end != text.c_str() && !*end && errno != ERANGE && std::isfinite(v);
}
bool read_integer(const std::string &text, long long &v) {
    char *end = nullptr;
    errno = 0;
    v = std::strtoll(text.c_str(), &end, 10);
    return !text.empty() && end != text.c_str() && !*end && errno != ERANGE;
}
} // namespace

double number(const std::string &opt, const std::string &text) {
    double v = 0;
    if (!read_number(text, v))
        throw Error(opt + ": '" + text + "' is not a number");
    return v;
}

double number(const std::string &opt, const std::string &text, double lo, double hi) {
    double v = 0;
    if (!read_number(text, v) || v < lo || v > hi)
        throw Error(opt + ": '" + text + "' must be a number in [" + shown(lo) + ", " + shown(hi) +
                    "]");
    return v;
}

long long integer(const std::string &opt, const std::string &text) {
    long long v = 0;
    if (!read_integer(text, v))
        throw Error(opt + ": '" + text + "' is not an integer");
    return v;
}

long long integer(const std::string &opt, const std::string &text, long long lo, long long hi) {
    long long v = 0;
    if (!read_integer(text, v) || v < lo || v > hi)
        throw Error(opt + ": '" + text + "' must be an integer in " + std::to_string(lo) + ".." +
                    std::to_string(hi));
    return v;
}

Size size(const std::string &opt, const std::string &text) {
    const size_t x = text.find('x');
    long long w = 0, h = 0;
    if (x == std::string::npos || !read_integer(text.substr(0, x), w) ||
        !read_integer(text.substr(x + 1), h) || w <= 0 || h <= 0 || w > INT_MAX || h > INT_MAX)
        throw Error(opt + ": '" + text + "' must be WIDTHxHEIGHT (e.g. 1280x720)");
    return {static_cast<int>(w), static_cast<int>(h)};
}

std::vector<std::string> split(const std::string &text, char sep) {
    std::vector<std::string> out;
    std::stringstream ss(text);
    std::string t;
    while (std::getline(ss, t, sep))
        out.push_back(t);
    return out;
}

} // namespace fringe::options
