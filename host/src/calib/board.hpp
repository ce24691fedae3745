// Calibration targets: the board specification of `fringe calibrate --board` and the detection of
// its inner corners in a camera image (chessboard, or ChArUco with OpenCV's aruco module).
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace fringe::calib {

enum class BoardKind { Checker, Charuco };

// `checker:COLSxROWS:SQUARE_MM` or `charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT]`.
// COLS x ROWS counts inner corners for both kinds (a ChArUco board of COLS x ROWS inner corners
// has (COLS + 1) x (ROWS + 1) squares). DICT is an OpenCV predefined dictionary name such as
// DICT_4X4_250 (the DICT_ prefix is optional); default DICT_4X4_250.
struct BoardSpec {
    BoardKind kind = BoardKind::Checker;
    int cols = 0, rows = 0; // inner corners
    double square_mm = 0;
    double marker_mm = 0; // charuco only
    std::string dictionary = "DICT_4X4_250";
    int corner_count() const { return cols * rows; }
};

// Throws fringe::Error naming the field that is wrong.
BoardSpec parse_board(const std::string &text);
std::string board_to_string(const BoardSpec &b);

// Board coordinates (mm, z = 0) of inner corner `id` (row-major: id = row * cols + col).
cv::Point3f board_corner(const BoardSpec &b, int id);

// Corners found in one image: image positions (sub-pixel, pixel centres at integers) and the ids
// of the corners they are (see board_corner).
struct BoardDetection {
    std::vector<cv::Point2f> image;
    std::vector<int> ids;
    std::string failure; // why nothing was found (empty when found)
    bool found() const { return failure.empty(); }
};

struct DetectParams {
    // Fewest ChArUco corners a view must show (a chessboard must show all of its corners).
    int min_charuco_corners = 12;
};

// Finds the board in an 8- or 16-bit grayscale image. A chessboard's corner order along the
// board is the one OpenCV reports (the board may be seen turned by 180 degrees; calibration is
// indifferent to that since the corner grid is symmetric).
BoardDetection detect_board(const BoardSpec &b, const cv::Mat &image, const DetectParams &p = {});

// The printable board image (8 bit) at `px_per_mm`, with a white margin of `margin_mm`.
cv::Mat draw_board(const BoardSpec &b, double px_per_mm, double margin_mm);

} // namespace fringe::calib
