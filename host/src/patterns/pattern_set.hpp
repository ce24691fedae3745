// Pattern sets: what a scan projects and everything the decoder needs to read the captures back
// (the manifest.json of DESIGN.md). The decoder never guesses: every parameter is in the manifest.
#pragma once

#include "patterns/phase_algorithm.hpp"

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace fringe::patterns {

enum class Method { Psp, Gray, GrayPsp, Heterodyne, Ftp };
enum class Axis { X, Y }; // X: vertical fringes coding projector columns; Y: rows

const char *method_name(Method m);
const char *axis_name(Axis a);

// One group of phase-shifted sinusoids: frame first_frame + n shows
//   v = 0.5 + 0.5 cos(2 pi c / period + shifts[n]), c the projector column (X) or row (Y).
struct PhaseLevel {
    Axis axis = Axis::X;
    double period = 16; // projector pixels (need not be an integer)
    int steps = 4;
    PhaseAlgorithm algorithm = PhaseAlgorithm::NStep;
    std::vector<double> shifts; // radians, algorithm_shifts(algorithm, steps)
    int first_frame = 0;
};

// Gray code: code index m = floor(c / unit). With inverse patterns, frames first_frame + 2 j and
// first_frame + 2 j + 1 show bit j (most significant first) of m ^ (m >> 1) and its inverse;
// without (`inverse` false, as many foreign captures are), frame first_frame + j shows bit j and
// the decoder decides it against a per-pixel threshold (see host/src/decode/README.md).
struct GrayBlock {
    Axis axis = Axis::X;
    int bits = 0;
    int unit = 1; // projector pixels per code index
    int first_frame = 0;
    bool inverse = true; // manifest key "inverse", written only when false
};

// Projector response compensation applied when the patterns were made: a sinusoid value v is
// written as the pattern value u whose emitted light is v (emitted = u^gamma, or a measured
// response table of 256 entries).
struct Compensation {
    std::string type = "none"; // "none", "gamma", "response"
    double gamma = 1.0;
    std::vector<double> response; // 256 emitted values for inputs 0..255 (type "response")
};

struct PatternSet {
    Method method = Method::Psp;
    int version = 1;
    int width = 0, height = 0;      // projector resolution
    std::string axes = "x";         // "x", "y" or "xy"
    std::vector<PhaseLevel> levels; // psp: coarse to fine per axis; heterodyne: 3 per axis;
                                    // gray-psp: one per axis
    std::vector<GrayBlock> gray;    // gray, gray-psp: one per axis
    int white_frame = -1, black_frame = -1;
    // ftp
    double carrier_period = 0;
    int carrier_frame = -1;
    int reference_frame = -1; // uniform mean level with one marker stripe; -1 when absent
    double marker_center = 0; // projector column of the marker stripe centre (phase 0 there)
    double marker_width = 0;  // projector pixels
    Compensation compensation;
    std::vector<std::string> files; // pattern files in projection order
    // The manifest's optional "frames": frame_files[i] is the file (in the frames folder) that
    // holds the capture of pattern i; ignored_files are files of that folder that are no frame.
    // Empty: the default names frame_0000.png, ... (DESIGN.md).
    std::vector<std::string> frame_files;
    std::vector<std::string> ignored_files;
};

// ---- generation ------------------------------------------------------------------------------

struct PspOptions {
    std::string axes = "x";
    std::vector<double> periods;         // empty: the default set for the projector
    std::vector<int> steps;              // one per period, or one for all; empty: default
    std::vector<std::string> algorithms; // one per period, or one for all; empty: nstep
};
struct GrayOptions {
    std::string axes = "x";
};
struct GrayPspOptions {
    std::string axes = "x";
    int period = 16; // even
    int steps = 4;
    std::string algorithm = "nstep";
};
struct HeterodyneOptions {
    std::string axes = "x";
    std::vector<double> periods; // three, increasing; empty: default
    int steps = 4;
    std::string algorithm = "nstep";
};
struct FtpOptions {
    double period = 8;
    bool reference = true;
};

// The default psp periods for a projector extent (see README.md: coarse period 1.1 x extent,
// finest 16 px, middle the geometric mean, 4 steps each).
std::vector<double> default_psp_periods(int extent);
std::vector<double> default_heterodyne_periods(int extent);

PatternSet make_psp(int width, int height, const PspOptions &opt, const Compensation &comp);
PatternSet make_gray(int width, int height, const GrayOptions &opt);
PatternSet make_gray_psp(int width, int height, const GrayPspOptions &opt,
                         const Compensation &comp);
PatternSet make_heterodyne(int width, int height, const HeterodyneOptions &opt,
                           const Compensation &comp);
PatternSet make_ftp(int width, int height, const FtpOptions &opt, const Compensation &comp);

// The images of a set (CV_8U, projector resolution), in projection order.
std::vector<cv::Mat> render_patterns(const PatternSet &set);

// Compensation from a gamma (> 0) or a response file (256 non-decreasing numbers, whitespace
// separated; emitted light for inputs 0..255). Throws fringe::Error naming the file.
Compensation gamma_compensation(double gamma);
Compensation load_response(const std::string &path);
// The 8-bit value written for sinusoid value v in [0, 1].
unsigned char encode_value(const Compensation &comp, double v);

// ---- manifest --------------------------------------------------------------------------------

std::string manifest_json(const PatternSet &set);
// Parses and validates a manifest; `where` names the file in errors.
PatternSet parse_manifest(const std::string &text, const std::string &where);
PatternSet load_manifest(const std::string &dir); // DIR/manifest.json
// Writes DIR/manifest.json and the PNGs; creates DIR. Throws fringe::Error on failure.
void write_pattern_set(const PatternSet &set, const std::string &dir);

// The role of every frame of the set, by frame index: "level L step K", "gray G bit B",
// "gray G bit B inverse", "white", "black", "carrier", "reference" (L, G: index into "levels"
// and "gray"). These are the roles a manifest's "frames" entries name.
std::vector<std::string> frame_roles(const PatternSet &set);

// Reads a manifest file: a regular file of at most 16 MiB (io/bounded_read.hpp). Every reader
// of a manifest (decode, render, calibrate, fsi) goes through here.
std::string read_manifest_text(const std::string &path, const std::string &what = "manifest");

// Number of frames the set expects; throws fringe::Error (prefixed by where) when the frame
// roles overlap, leave gaps or do not match `files`.
int expected_frames(const PatternSet &set, const std::string &where);

} // namespace fringe::patterns
