// Fourier single-pixel imaging pattern sets (methods "fsi" and "fsi-local"): which 2D sinusoids a
// scan projects, in what order, and the manifest.json that tells the decoder. Formulas and the
// frame order are in host/src/fsi/README.md.
//
// A set covers a rectangle of the projector (`region`, black outside) with a grid of cells of
// `block` x `block` projector pixels. Frequency (kx, ky) of a grid_w x grid_h grid, shift s:
//   v(cell cx, cy) = 0.5 + 0.5 cos(2 pi (kx cx / grid_w + ky cy / grid_h) + s pi / 2)
// "fsi":       the grid spans the region once (region = grid * block).
// "fsi-local": the grid is p x p cells, repeated over the region (cx = cell index mod p); a
//              coarse psp set (both axes) follows the sinusoids and locates the p x p tile.
// Only one frequency of each conjugate pair (k, -k) is projected; self-conjugate frequencies
// (the DC and the Nyquist terms) are real and need two shifts (0, pi), the others four.
#pragma once

#include "patterns/pattern_set.hpp"

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace fringe::fsi {

enum class Method { Full, Local }; // "fsi", "fsi-local"
const char *method_name(Method m);
// The method called `name` ("fsi", "fsi-local": rows of patterns/methods.hpp); false otherwise.
bool find_method(const std::string &name, Method &m);
// ... or throws fringe::Error "WHERE: "NAME" is not fsi or fsi-local".
Method parse_method(const std::string &name, const std::string &where);

// One projected frequency and where its coefficient is accumulated.
struct Frequency {
    int kx = 0, ky = 0;
    bool real_only = false; // self-conjugate: H(k) is real, two shifts
    int plane_re = 0;       // coefficient plane of Re D(k)
    int plane_im = -1;      // coefficient plane of Im D(k); -1 when real_only
    int first_frame = 0;    // frames first_frame + i for the shifts (0, 1, 2, 3) or (0, 2)
};

struct FsiSet {
    Method method = Method::Local;
    int version = 1;
    int width = 0, height = 0;  // projector resolution
    cv::Rect region;            // projector pixels lit by the sinusoids
    int block = 1;              // projector pixels per grid cell, both axes
    int grid_w = 0, grid_h = 0; // sinusoid period in cells (fsi-local: p x p)
    patterns::Compensation compensation;
    std::vector<Frequency> freqs; // derived from the grid (canonical order, see README.md)
    int fsi_frames = 0;           // frames of the sinusoids (first in projection order)
    patterns::PatternSet coarse;  // fsi-local: psp set, its frame i is frame fsi_frames + i
    bool has_coarse = false;
    std::vector<std::string> files; // all patterns in projection order

    int planes() const { return grid_w * grid_h; } // real coefficients per camera pixel
    int total_frames() const { return static_cast<int>(files.size()); }
};

struct FsiOptions {
    Method method = Method::Local;
    cv::Rect region;                    // empty: the whole projector
    int block = 1;                      // projector pixels per cell
    int period = 16;                    // fsi-local: p (power of two, 4..64)
    int grid_w = 0;                     // fsi: cells across the region (0: region width / block)
    int grid_h = 0;                     // fsi: cells down the region (0: region height / block)
    std::vector<double> coarse_periods; // fsi-local coarse psp periods (empty: psp default)
};

// The frequencies of a grid_w x grid_h grid in canonical order, with planes and frames assigned.
// Returns the number of frames they take.
int make_frequencies(int grid_w, int grid_h, std::vector<Frequency> &out);

// Builds a set; throws fringe::Error naming the option that is impossible.
FsiSet make_fsi_set(int width, int height, const FsiOptions &opt,
                    const patterns::Compensation &comp);

// Sinusoid value (0..1, before compensation) of frequency `f`, shift `s` (0..3) at projector
// pixel (x, y); 0 outside the region.
double pattern_value(const FsiSet &set, const Frequency &f, int shift, int x, int y);
// The 8-bit image of frame `frame` (0 .. total_frames() - 1); a coarse frame renders the whole
// coarse set (use render_coarse for all of them at once).
std::vector<cv::Mat> render_coarse(const FsiSet &set);
cv::Mat render_frame(const FsiSet &set, int frame);

// Frame roles: for a sinusoid frame, its frequency index and shift; -1 for coarse frames.
struct FrameRole {
    int freq = -1;
    int shift = 0;
};
std::vector<FrameRole> frame_roles(const FsiSet &set);

// Manifest text, and parsing with validation (`where` names the file in every error).
std::string manifest_json(const FsiSet &set);
FsiSet parse_manifest(const std::string &text, const std::string &where);
FsiSet load_manifest(const std::string &dir); // DIR/manifest.json
// Whether DIR/manifest.json names method fsi or fsi-local (false when unreadable).
bool is_fsi_manifest(const std::string &dir);
// Writes DIR/manifest.json and every pattern PNG (creates DIR). Calls `progress(done, total)`
// after each pattern when given.
void write_fsi_set(const FsiSet &set, const std::string &dir,
                   void (*progress)(int done, int total) = nullptr);

} // namespace fringe::fsi
