// `fringe decode`: captured frames + pattern set + calibration -> point cloud, pictures, report.
#include "command.hpp"

#include "fsi/cli.hpp"

#include "core/error.hpp"
#include "decode/device.hpp"
#include "decode/pipeline.hpp"
#include "io/atomic.hpp"

#include <cstdio>
#include <string>

namespace {

using fringe::Error;

const char *kUsage =
    "usage: fringe decode --patterns DIR --frames DIR --calib FILE --out DIR\n"
    "                     [--device auto|opencl|cpu-ref]   (cpu: the same as cpu-ref)\n"
    "writes OUT/cloud.ply, depth.png (+ depth16.png in 0.1 mm, depth.tiff in mm), phase.png,\n"
    "quality.png, reasons.png and report.json\n";

int run(int argc, char **argv) {
    // Translucent-object methods (fsi, fsi-local) stream frames through their own decoder.
    for (int i = 1; i + 1 < argc; ++i)
        if (std::string(argv[i]) == "--patterns" && fringe::fsi::handles_patterns_dir(argv[i + 1]))
            return fringe::fsi::decode_main(argc, argv);
    fringe::decode::DecodeJob job;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc)
                throw Error(a + ": missing value");
            return argv[++i];
        };
        if (a == "--help" || a == "-h") {
            std::fputs(kUsage, stdout);
            return 0;
        } else if (a == "--patterns") {
            job.patterns_dir = value();
        } else if (a == "--frames") {
            job.frames_dir = value();
        } else if (a == "--calib") {
            job.calib_path = value();
        } else if (a == "--out") {
            job.out_dir = value();
        } else if (a == "--device") {
            job.device = fringe::decode::parse_device(value(), "--device");
        } else {
            throw Error("unknown option '" + a + "' (see fringe decode --help)");
        }
    }
    if (job.patterns_dir.empty() || job.frames_dir.empty() || job.calib_path.empty() ||
        job.out_dir.empty())
        throw Error("--patterns, --frames, --calib and --out are required (see fringe decode "
                    "--help)");
    // Written aside and moved into place whole: a failure leaves no partial folder.
    {
        std::string final_dir = job.out_dir;
        while (final_dir.size() > 1 && final_dir.back() == '/')
            final_dir.pop_back();
        job.report_aside = final_dir + ".report.json";
    }
    fringe::io::OutputDir out(job.out_dir);
    job.out_dir = out.path();
    const std::string report = fringe::decode::run_decode_job(job);
    out.commit();
    std::fputs(report.c_str(), stdout);
    return 0;
}

fringe::cli::Registration reg("decode", "decode captured frames into a point cloud", run);
} // namespace
