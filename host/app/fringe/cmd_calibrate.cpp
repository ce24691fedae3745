// `fringe calibrate`: geometric calibration of the rig, or the projector response; with
// --guided, a guided capture through fringed (calib-pose per board pose, then calib-finish).
#include "command.hpp"

#include "core/options.hpp"

#include "calib/cli.hpp"
#include "core/error.hpp"
#include "daemon/server.hpp"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <string>
#include <unistd.h>

using nlohmann::json;
using namespace fringe;

namespace {

const char *kGuidedHelp =
    "usage: fringe calibrate --guided --board SPEC --views DIR [--out calib.yml]\n"
    "                        [--socket PATH] [--poses N] [--min-poses N] [--exposure-us N]\n"
    "                        [--max-retries N] [--sim-scenes FILE,FILE,...]\n"
    "  Captures board poses through fringed: move the board, press Enter, and the daemon\n"
    "  captures the calib set and says whether the board was found and the pose adds\n"
    "  information; only such poses are kept (DIR/pose_NN). Type c + Enter (or end the input)\n"
    "  to calibrate, q + Enter to stop without calibrating. DIR may already hold poses of an\n"
    "  earlier session with the same board: they count.\n"
    "  --poses N       N captures without prompts (scripts), then calibrate\n"
    "  --out FILE      calibration file (default DIR/calib.yml; report and residuals beside it)\n"
    "  --sim-scenes    sim bench only: the scene JSON the sim camera shows at each capture\n"
    "  --socket PATH   the daemon's socket (default $FRINGE_SOCKET or /run/fringe/fringed.sock)\n";

std::string absolute(const std::string &p) {
    return std::filesystem::absolute(p).lexically_normal().string();
}

int guided_main(int argc, char **argv) {
    std::string socket = daemon::default_socket(), board, views, out;
    std::vector<std::string> scenes;
    int poses = -1;
    json opts = json::object();
    for (int i = 1; i < argc; i++) {
        const std::string a = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc)
                throw Error("option " + a + " needs a value");
            return argv[++i];
        };
        auto integer = [&](long lo, long hi) {
            return static_cast<int>(fringe::options::integer(a, value(), lo, hi));
        };
        if (a == "--help" || a == "-h") {
            std::fputs(kGuidedHelp, stdout);
            return 0;
        } else if (a == "--guided") {
        } else if (a == "--socket") {
            socket = value();
        } else if (a == "--board") {
            board = value();
        } else if (a == "--views") {
            views = absolute(value());
        } else if (a == "--out") {
            out = absolute(value());
        } else if (a == "--poses") {
            poses = integer(0, 10000);
        } else if (a == "--min-poses") {
            opts["min_poses"] = integer(3, 1000);
        } else if (a == "--exposure-us") {
            opts["exposure_us"] = integer(1, 10000000);
        } else if (a == "--max-retries") {
            opts["max_retries"] = integer(0, 20);
        } else if (a == "--sim-scenes") {
            const std::string list = value();
            size_t start = 0;
            while (start <= list.size()) {
                const size_t comma = list.find(',', start);
                const std::string f = list.substr(start, comma - start);
                if (!f.empty())
                    scenes.push_back(absolute(f));
                if (comma == std::string::npos)
                    break;
                start = comma + 1;
            }
        } else {
            throw Error("unknown option '" + a + "' (see fringe calibrate --guided --help)");
        }
    }
    if (views.empty())
        throw Error("--guided needs --views DIR (the folder the poses go to)");
    const bool interactive = poses < 0;
    int attempt = 0, kept = 0;
    bool enough = false;
    for (;; attempt++) {
        if (!interactive && attempt >= poses)
            break;
        if (interactive) {
            std::fprintf(stderr,
                         "move the board to a new pose and press Enter (c: calibrate, q: quit) ");
            std::fflush(stderr);
            std::string line;
            if (!std::getline(std::cin, line) || line == "c")
                break;
            if (line == "q")
                return 1;
        }
        json req = opts;
        req["cmd"] = "calib-pose";
        req["views"] = views;
        if (!board.empty())
            req["board"] = board;
        if (attempt < static_cast<int>(scenes.size()))
            req["sim_scene"] = scenes[static_cast<size_t>(attempt)];
        const json r = daemon::call_daemon(socket, req);
        if (!r.contains("found")) // refused, or the capture failed: nothing was checked
            throw Error(r.value("error", std::string("calib-pose failed")));
        kept = r.value("poses", 0);
        enough = r.value("enough", false);
        std::printf("capture %d: %s: %s (%d pose(s) kept, %s)\n", attempt + 1,
                    r.value("kept", false) ? r.value("pose", std::string()).c_str() : "not kept",
                    r.value("message", std::string()).c_str(), kept,
                    r.value("enough_message", std::string()).c_str());
        std::fflush(stdout);
    }
    if (!enough)
        std::fprintf(stderr, "fringe calibrate: %d pose(s) kept; calibrating anyway\n", kept);
    json fin = {{"cmd", "calib-finish"}, {"views", views}};
    if (!out.empty())
        fin["out"] = out;
    if (!board.empty())
        fin["board"] = board;
    if (opts.contains("min_poses"))
        fin["min_views"] = opts["min_poses"];
    const json r = daemon::call_daemon(socket, fin);
    if (!r.value("ok", false))
        throw Error(r.value("error", std::string("calib-finish failed")));
    std::printf("calibrated from %d of %d views: camera rms %.3f px, projector rms %.3f px, "
                "baseline %.2f mm -> %s\n",
                r.value("views_used", 0), r.value("views", 0), r.value("camera_rms_px", 0.0),
                r.value("projector_rms_px", 0.0), r.value("baseline_mm", 0.0),
                r.value("out", std::string()).c_str());
    return 0;
}

int run(int argc, char **argv) {
    for (int i = 1; i < argc; i++)
        if (!std::strcmp(argv[i], "--guided"))
            return guided_main(argc, argv);
    return calib::calibrate_main(argc, argv);
}

} // namespace

static fringe::cli::Registration reg("calibrate",
                                     "calibrate camera, projector and pose (or --response, "
                                     "--guided through fringed)",
                                     run);
