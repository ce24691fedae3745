// The methods `fringe patterns` writes and `fringe decode` reads: one table that the CLI help,
// the manifest parser, the scan jobs (fringed, `fringe scan`) and the docs test read. A new
// method is one row here plus its generator and decoder.
#pragma once

#include "patterns/pattern_set.hpp"

#include <string>
#include <vector>

namespace fringe::patterns {

// Which module makes and decodes a method's sets.
enum class Family {
    Structured,  // patterns/ + decode/: a PatternSet with a manifest.json of DESIGN.md
    Translucent, // fsi/: Fourier single-pixel imaging sets (host/src/fsi/README.md)
    Calibration, // calib/: capture sets for `fringe calibrate` (host/src/calib/README.md)
};

struct MethodInfo {
    const char *name;    // the word of --method and of the manifest's "method"
    const char *summary; // one line for --help
    Family family;
    Method method;  // the PatternSet method (Structured only)
    bool two_axes;  // codes projector rows too (--axes y, xy)
    bool scannable; // a scan job makes and decodes it (fringed `scan`, `fringe scan`)
};

// Every method, in the order of the help texts.
const std::vector<MethodInfo> &method_table();
// The row of `name`, nullptr when there is none.
const MethodInfo *find_method(const std::string &name);
// The names of the rows `pick` accepts, joined by `sep` ("psp, gray, ...").
std::string method_names(bool (*pick)(const MethodInfo &), const char *sep = ", ");
bool is_structured(const MethodInfo &m);
bool is_scannable(const MethodInfo &m);
// The Structured method called `name`; throws fringe::Error "WHERE: unknown method "NAME"
// (known: ...)" otherwise.
Method parse_method(const std::string &name, const std::string &where);

// Every generator option of a Structured method, as `fringe patterns` takes them; each method
// reads the ones it has (the table in cmd_patterns' help) and rejects the others it cannot take.
struct SetOptions {
    std::string axes = "x";
    std::vector<double> periods;         // psp, heterodyne
    std::vector<int> steps;              // psp: per period; gray-psp, heterodyne: one
    std::vector<std::string> algorithms; // as steps
    double period = -1;                  // gray-psp (even integer), ftp carrier; <= 0: default
    bool reference = true;               // ftp
};
// The pattern set of a Structured method for a width x height projector. Throws fringe::Error
// naming the option (--period, --steps/--algorithm, --axes) that the method cannot take.
PatternSet make_set(Method method, int width, int height, const SetOptions &opt,
                    const Compensation &comp);

} // namespace fringe::patterns
