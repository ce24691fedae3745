// Board specification parsing and corner detection.
#include "calib/board.hpp"

#include "core/error.hpp"

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>

namespace fringe::calib {

namespace {

std::vector<std::string> split(const std::string &s, char sep) {
    std::vector<std::string> out;
    std::string cur;
    for (char c : s) {
        if (c == sep) {
            out.push_back(cur);
            cur.clear();
        } else {
            cur += c;
        }
    }
    out.push_back(cur);
    return out;
}

double parse_mm(const std::string &s, const std::string &what, const std::string &spec) {
    char *end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || *end || !std::isfinite(v) || !(v > 0) || v > 10000)
        throw Error("--board " + spec + ": " + what + " must be a positive length in mm, got '" +
                    s + "'");
    return v;
}

struct DictName {
    const char *name;
    int id;
    int size;
};
const DictName kDicts[] = {
    {"DICT_4X4_50", cv::aruco::DICT_4X4_50, 50},
    {"DICT_4X4_100", cv::aruco::DICT_4X4_100, 100},
    {"DICT_4X4_250", cv::aruco::DICT_4X4_250, 250},
    {"DICT_4X4_1000", cv::aruco::DICT_4X4_1000, 1000},
    {"DICT_5X5_50", cv::aruco::DICT_5X5_50, 50},
    {"DICT_5X5_100", cv::aruco::DICT_5X5_100, 100},
    {"DICT_5X5_250", cv::aruco::DICT_5X5_250, 250},
    {"DICT_5X5_1000", cv::aruco::DICT_5X5_1000, 1000},
    {"DICT_6X6_50", cv::aruco::DICT_6X6_50, 50},
    {"DICT_6X6_100", cv::aruco::DICT_6X6_100, 100},
    {"DICT_6X6_250", cv::aruco::DICT_6X6_250, 250},
    {"DICT_6X6_1000", cv::aruco::DICT_6X6_1000, 1000},
    {"DICT_7X7_50", cv::aruco::DICT_7X7_50, 50},
    {"DICT_7X7_100", cv::aruco::DICT_7X7_100, 100},
    {"DICT_7X7_250", cv::aruco::DICT_7X7_250, 250},
    {"DICT_7X7_1000", cv::aruco::DICT_7X7_1000, 1000},
    {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL, 1024},
};

const DictName &find_dict(const std::string &name, const std::string &spec) {
    std::string n = name;
    std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return std::toupper(c); });
    if (n.rfind("DICT_", 0) != 0)
        n = "DICT_" + n;
    for (const auto &d : kDicts)
        if (n == d.name)
            return d;
    std::string known;
    for (const auto &d : kDicts)
        known += std::string(known.empty() ? "" : ", ") + d.name;
    throw Error("--board " + spec + ": unknown dictionary '" + name + "' (known: " + known + ")");
}

cv::Ptr<cv::aruco::CharucoBoard> charuco_board(const BoardSpec &b) {
    const auto dict = cv::aruco::getPredefinedDictionary(find_dict(b.dictionary, "").id);
    return cv::aruco::CharucoBoard::create(b.cols + 1, b.rows + 1, static_cast<float>(b.square_mm),
                                           static_cast<float>(b.marker_mm), dict);
}

cv::Mat to_8bit(const cv::Mat &image) {
    if (image.empty())
        throw Error("board detection: empty image");
    if (image.channels() != 1)
        throw Error("board detection: the image must be one-channel grayscale");
    if (image.depth() == CV_8U)
        return image;
    if (image.depth() != CV_16U)
        throw Error("board detection: the image must be 8- or 16-bit");
    // Stretch to the image's own range so a dim 16-bit capture keeps its contrast.
    double lo = 0, hi = 0;
    cv::minMaxLoc(image, &lo, &hi);
    cv::Mat out;
    image.convertTo(out, CV_8U, hi > lo ? 255.0 / (hi - lo) : 1.0,
                    hi > lo ? -lo * 255.0 / (hi - lo) : 0.0);
    return out;
}

// Refinement window: 40 % of the smallest spacing between neighbouring corners, within 2..15 px.
int subpix_window(const std::vector<cv::Point2f> &pts, int cols, int rows) {
    double spacing = 1e9;
    for (int j = 0; j < rows; ++j)
        for (int i = 0; i < cols; ++i) {
            const size_t k = static_cast<size_t>(j * cols + i);
            if (i + 1 < cols)
                spacing = std::min(spacing, cv::norm(pts[k] - pts[k + 1]));
            if (j + 1 < rows)
                spacing = std::min(spacing, cv::norm(pts[k] - pts[k + static_cast<size_t>(cols)]));
        }
    return std::clamp(static_cast<int>(spacing * 0.4), 2, 15);
}

} // namespace

BoardSpec parse_board(const std::string &text) {
    const auto parts = split(text, ':');
    BoardSpec b;
    if (parts[0] == "checker") {
        b.kind = BoardKind::Checker;
        if (parts.size() != 3)
            throw Error("--board " + text + ": expected checker:COLSxROWS:SQUARE_MM");
    } else if (parts[0] == "charuco") {
        b.kind = BoardKind::Charuco;
        if (parts.size() != 4 && parts.size() != 5)
            throw Error("--board " + text +
                        ": expected charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT]");
    } else {
        throw Error("--board " + text + ": unknown board type '" + parts[0] +
                    "' (known: checker, charuco)");
    }
    {
        const std::string &sz = parts[1];
        const auto x = sz.find('x');
        char *e1 = nullptr, *e2 = nullptr;
        long c = 0, r = 0;
        if (x != std::string::npos) {
            const std::string cs = sz.substr(0, x), rs = sz.substr(x + 1);
            c = std::strtol(cs.c_str(), &e1, 10);
            r = std::strtol(rs.c_str(), &e2, 10);
            if (cs.empty() || rs.empty() || *e1 || *e2)
                c = r = 0;
        }
        if (c < 2 || r < 2 || c > 200 || r > 200)
            throw Error("--board " + text + ": COLSxROWS must be two counts of inner corners, " +
                        "each 2..200, got '" + sz + "'");
        if (b.kind == BoardKind::Checker && c < 3 && r < 3)
            throw Error("--board " + text +
                        ": a chessboard needs at least 3 inner corners along "
                        "one side");
        b.cols = static_cast<int>(c);
        b.rows = static_cast<int>(r);
    }
    b.square_mm = parse_mm(parts[2], "SQUARE_MM", text);
    if (b.kind == BoardKind::Charuco) {
        b.marker_mm = parse_mm(parts[3], "MARKER_MM", text);
        if (!(b.marker_mm < b.square_mm))
            throw Error("--board " + text + ": MARKER_MM must be smaller than SQUARE_MM");
        if (parts.size() == 5)
            b.dictionary = parts[4];
        const DictName &d = find_dict(b.dictionary, text);
        b.dictionary = d.name;
        const int markers = ((b.cols + 1) * (b.rows + 1)) / 2;
        if (markers > d.size)
            throw Error("--board " + text + ": the board needs " + std::to_string(markers) +
                        " markers but " + d.name + " has only " + std::to_string(d.size));
    }
    return b;
}

std::string board_to_string(const BoardSpec &b) {
    std::ostringstream s;
    s << (b.kind == BoardKind::Checker ? "checker:" : "charuco:") << b.cols << "x" << b.rows << ":"
      << b.square_mm;
    if (b.kind == BoardKind::Charuco)
        s << ":" << b.marker_mm << ":" << b.dictionary;
    return s.str();
}

cv::Point3f board_corner(const BoardSpec &b, int id) {
    const int i = id % b.cols, j = id / b.cols;
    return {static_cast<float>(i * b.square_mm), static_cast<float>(j * b.square_mm), 0.f};
}

BoardDetection detect_board(const BoardSpec &b, const cv::Mat &image, const DetectParams &p) {
    BoardDetection d;
    const cv::Mat img = to_8bit(image);
    if (b.kind == BoardKind::Checker) {
        std::vector<cv::Point2f> pts;
        // The sector-based detector localises corners two to three times better than the
        // classic one with cornerSubPix; the classic one is the fallback.
        // (CALIB_CB_NORMALIZE_IMAGE makes it miss boards in OpenCV 4.6: not used.)
        bool ok =
            cv::findChessboardCornersSB(img, cv::Size(b.cols, b.rows), pts, cv::CALIB_CB_ACCURACY);
        if (!ok || static_cast<int>(pts.size()) != b.corner_count()) {
            pts.clear();
            ok = cv::findChessboardCorners(img, cv::Size(b.cols, b.rows), pts,
                                           cv::CALIB_CB_ADAPTIVE_THRESH |
                                               cv::CALIB_CB_NORMALIZE_IMAGE);
            if (ok && static_cast<int>(pts.size()) == b.corner_count()) {
                const int w = subpix_window(pts, b.cols, b.rows);
                cv::cornerSubPix(
                    img, pts, cv::Size(w, w), cv::Size(-1, -1),
                    cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 100, 1e-4));
            }
        }
        if (!ok || static_cast<int>(pts.size()) != b.corner_count()) {
            d.failure =
                "no " + std::to_string(b.cols) + "x" + std::to_string(b.rows) + " chessboard found";
            return d;
        }
        d.image = pts;
        for (int k = 0; k < b.corner_count(); ++k)
            d.ids.push_back(k);
        return d;
    }
    const auto board = charuco_board(b);
    std::vector<std::vector<cv::Point2f>> marker_corners, rejected;
    std::vector<int> marker_ids;
    auto params = cv::aruco::DetectorParameters::create();
    params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
    cv::aruco::detectMarkers(img, board->dictionary, marker_corners, marker_ids, params, rejected);
    if (marker_ids.empty()) {
        d.failure = "no ArUco markers of " + b.dictionary + " found";
        return d;
    }
    std::vector<cv::Point2f> pts;
    std::vector<int> ids;
    cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, img, board, pts, ids);
    if (static_cast<int>(ids.size()) < p.min_charuco_corners) {
        d.failure = "only " + std::to_string(ids.size()) + " ChArUco corners found (" +
                    std::to_string(marker_ids.size()) + " markers), need " +
                    std::to_string(p.min_charuco_corners);
        return d;
    }
    // interpolateCornersCharuco refines with cornerSubPix already; OpenCV's chessboard corner
    // ids are row-major over the inner corners, like board_corner().
    d.image = pts;
    d.ids = ids;
    return d;
}

cv::Mat draw_board(const BoardSpec &b, double px_per_mm, double margin_mm) {
    if (!(px_per_mm > 0) || !(margin_mm >= 0))
        throw Error("draw_board: scale must be positive and the margin non-negative");
    const int sq_px = static_cast<int>(std::lround(b.square_mm * px_per_mm));
    const int margin = static_cast<int>(std::lround(margin_mm * px_per_mm));
    const int w = (b.cols + 1) * sq_px + 2 * margin, h = (b.rows + 1) * sq_px + 2 * margin;
    cv::Mat img;
    if (b.kind == BoardKind::Charuco) {
        charuco_board(b)->draw(cv::Size(w, h), img, margin, 1);
        return img;
    }
    img = cv::Mat(h, w, CV_8U, cv::Scalar(255));
    for (int j = 0; j <= b.rows; ++j)
        for (int i = 0; i <= b.cols; ++i)
            if ((i + j) % 2 == 0)
                img(cv::Rect(margin + i * sq_px, margin + j * sq_px, sq_px, sq_px)).setTo(0);
    return img;
}

} // namespace fringe::calib
