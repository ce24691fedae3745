// The OpenCL half of the FSI decoder: on the process's ocl::Runtime (the decoder's context and
// queue), one program per grid shape and coefficient type (built ahead by prepare_opencl or on
// first use, and cached on disk like every program of the runtime), and the chunked launch of
// fsi_transform_vec (power-of-two grids) or fsi_transform with progress.
#include "core/error.hpp"
#include "fsi/accumulator.hpp"
#include "fsi/decode.hpp"
#include "ocl/runtime.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <mutex>

extern const char fringe_cl_fsi[];

namespace fringe::fsi {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr int kMaxKernelCells = 1024; // private arrays of the kernel: grid_w * grid_h <= this
constexpr size_t kWorkGroup = 8;
constexpr int kLanes = 8; // pixels per work-item of fsi_transform_vec (16 measured no faster)

// "c0,s0,c1,s1,..": cos and sin of 2 pi k / n, k < n, as a build option (no spaces).
std::string twiddle_init(int n) {
    std::string r;
    char buf[64];
    for (int k = 0; k < n; ++k) {
        std::snprintf(buf, sizeof buf, "%s%.9g,%.9g", k ? "," : "", std::cos(2 * kPi * k / n),
                      std::sin(2 * kPi * k / n));
        r += buf;
    }
    return r;
}

using ocl::Buffer;
using ocl::Runtime;

// A kernel object of this call's own (the program is the runtime's, shared): transform_opencl may
// run on several threads.
struct Kern {
    cl_kernel k = nullptr;
    ~Kern() {
        if (k)
            clReleaseKernel(k);
    }
};

std::string build_options(const FsiSet &s, int bits) {
    return "-cl-fast-relaxed-math -DGW=" + std::to_string(s.grid_w) +
           " -DGH=" + std::to_string(s.grid_h) + " -DCOEF_T=" + (bits == 8 ? "short" : "int") +
           " -DLOCAL=" + (s.method == Method::Local ? "1" : "0") +
           " -DVW=" + std::to_string(kLanes) + " -DTWX_INIT=" + twiddle_init(s.grid_w) +
           " -DTWY_INIT=" + twiddle_init(s.grid_h);
}

cl_program fsi_program(Runtime &rt, const FsiSet &s, int bits) {
    return rt.program("fsi", fringe_cl_fsi, build_options(s, bits));
}
} // namespace

void prepare_opencl(const FsiSet &s, int bits) {
    Runtime *rt = Runtime::get();
    if (rt && s.planes() <= kMaxKernelCells)
        fsi_program(*rt, s, bits);
}

bool transform_opencl(const FsiSet &s, const Spectra &sp, const PixelGeometry &geo,
                      const FsiParams &prm, std::vector<Spot> &spots, std::string *device,
                      const Progress &progress) {
    std::string why;
    Runtime *rt = Runtime::get(&why);
    if (!rt) {
        if (device)
            *device = why;
        return false;
    }
    if (s.planes() > kMaxKernelCells) {
        if (device)
            *device = "grid " + std::to_string(s.grid_w) + "x" + std::to_string(s.grid_h) +
                      " is larger than the kernel's " + std::to_string(kMaxKernelCells) + " cells";
        return false;
    }
    const int npix = static_cast<int>(sp.pixels());
    const bool local = s.method == Method::Local;
    cl_program prog = fsi_program(*rt, s, sp.bits);
    // Power-of-two grids: kLanes pixels per work-item in vector lanes; otherwise one pixel each.
    const auto pow2 = [](int n) { return n >= 2 && (n & (n - 1)) == 0; };
    const bool vec = pow2(s.grid_w) && pow2(s.grid_h);
    const int lanes = vec ? kLanes : 1;
    Kern k;
    cl_int err;
    k.k = clCreateKernel(prog, vec ? "fsi_transform_vec" : "fsi_transform", &err);
    ocl::check(err, "clCreateKernel");

    // Source table of the Hermitian half: which plane holds Re/Im of H(kx, ky), and the sign of Im.
    const int half = s.grid_h / 2 + 1;
    std::vector<cl_int4> src(static_cast<size_t>(half) * s.grid_w);
    for (const Frequency &f : s.freqs) {
        const int cx = (s.grid_w - f.kx) % s.grid_w, cy = (s.grid_h - f.ky) % s.grid_h;
        if (f.ky < half)
            src[static_cast<size_t>(f.ky) * s.grid_w + f.kx] = {
                {f.plane_re, f.real_only ? -1 : f.plane_im, 1, 0}};
        if (cy < half)
            src[static_cast<size_t>(cy) * s.grid_w + cx] = {
                {f.plane_re, f.real_only ? -1 : f.plane_im, -1, 0}};
    }
    std::vector<cl_float2> dummy(1, cl_float2{{0, 0}});

    Buffer coef, srcb, lineb, coarseb, cellsb, outb;
    {
        // The coefficients are the bulk of the memory: use them in place, no device copy.
        const void *host = sp.bits == 8 ? static_cast<const void *>(sp.c16.data())
                                        : static_cast<const void *>(sp.c32.data());
        const size_t bytes = sp.bits == 8 ? sp.c16.size() * 2 : sp.c32.size() * 4;
        ocl::wrap_input(*rt, coef, host, bytes, "clCreateBuffer");
    }
    ocl::copy_input(*rt, srcb, src.data(), src.size() * sizeof(cl_int4), "clCreateBuffer");
    // Per-pixel inputs and the output in place in host memory (no copies).
    const cv::Mat line = geo.line.isContinuous() ? geo.line : geo.line.clone();
    ocl::wrap_input(*rt, lineb, line.data, line.total() * sizeof(cl_float4), "clCreateBuffer");
    const cv::Mat &g2 = local ? geo.coarse : geo.cells;
    const cv::Mat c2 = g2.isContinuous() ? g2 : g2.clone();
    Buffer &used = local ? coarseb : cellsb, &unused = local ? cellsb : coarseb;
    ocl::wrap_input(*rt, used, c2.data, c2.total() * sizeof(cl_float2), "clCreateBuffer");
    ocl::copy_input(*rt, unused, dummy.data(), sizeof(cl_float2), "clCreateBuffer");
    // Zero-filled here: first touches of fresh pages inside the kernel measured slower.
    const size_t nout = static_cast<size_t>(npix);
    std::vector<cl_float8> outv;
    outv.reserve(nout);
    advise_huge_pages(outv.data(), nout * sizeof(cl_float8));
    outv.resize(nout);
    cl_float8 *const out = outv.data();
    ocl::wrap_host(*rt, outb, out, nout * sizeof(cl_float8), ocl::Access::WriteOnly,
                   "clCreateBuffer");

    const cl_float4 gp = {
        {float(s.region.x), float(s.region.y), float(s.block), 0.5f * float(s.block - 1)}};
    const cl_int rcw = s.region.width / s.block, rch = s.region.height / s.block;
    const cl_float band = float(prm.epipolar_band);
    const cl_int win = prm.window;
    const cl_int est = static_cast<cl_int>(prm.estimator);
    const cl_int np = npix;
    int a = 0;
    ocl::set_arg_mem(k.k, a++, coef);
    ocl::set_arg(k.k, a++, np);
    ocl::set_arg_mem(k.k, a++, srcb);
    ocl::set_arg_mem(k.k, a++, lineb);
    ocl::set_arg_mem(k.k, a++, coarseb);
    ocl::set_arg_mem(k.k, a++, cellsb);
    ocl::set_arg(k.k, a++, gp);
    ocl::set_arg(k.k, a++, rcw);
    ocl::set_arg(k.k, a++, rch);
    ocl::set_arg(k.k, a++, band);
    ocl::set_arg(k.k, a++, win);
    ocl::set_arg(k.k, a++, est);
    const int first_arg = a++;
    a++; // end
    ocl::set_arg_mem(k.k, a++, outb);

    const int chunks = 16;
    // Chunks of whole vector groups (aligned loads).
    const int align = lanes * static_cast<int>(kWorkGroup);
    const int per = ((npix + chunks - 1) / chunks + align - 1) / align * align;
    for (int first = 0; first < npix; first += per) {
        const cl_int f = first;
        ocl::set_arg(k.k, first_arg, f);
        // A small work-group keeps the per-item private arrays (a few KiB each) within the
        // CPU device's stack; the global size is rounded up and the kernel skips the tail.
        const size_t n = static_cast<size_t>(std::min(per, npix - first));
        const size_t items = (n + lanes - 1) / lanes;
        const size_t lsz = kWorkGroup, gsz = (items + lsz - 1) / lsz * lsz;
        const cl_int e = first + static_cast<cl_int>(n);
        ocl::set_arg(k.k, first_arg + 1, e);
        ocl::check(
            clEnqueueNDRangeKernel(rt->queue(), k.k, 1, nullptr, &gsz, &lsz, 0, nullptr, nullptr),
            "clEnqueueNDRangeKernel");
        ocl::check(clFinish(rt->queue()), "clFinish");
        if (progress)
            progress("transform", first + static_cast<long>(n), npix);
    }
    // Mapping makes the kernel's writes visible in `out` (in place on a CPU device).
    void *mapped = clEnqueueMapBuffer(rt->queue(), outb.mem, CL_TRUE, CL_MAP_READ, 0,
                                      nout * sizeof(cl_float8), 0, nullptr, nullptr, &err);
    ocl::check(err, "clEnqueueMapBuffer");
    if (mapped != out)
        std::copy_n(static_cast<const cl_float8 *>(mapped), nout, out);
    ocl::check(clEnqueueUnmapMemObject(rt->queue(), outb.mem, mapped, 0, nullptr, nullptr),
               "clEnqueueUnmapMemObject");
    ocl::check(clFinish(rt->queue()), "clFinish");
    spots.clear();
    spots.shrink_to_fit();
    spots.reserve(nout);
    advise_huge_pages(spots.data(), nout * sizeof(Spot));
    spots.resize(nout);
    for (size_t i = 0; i < nout; ++i) {
        const cl_float8 &o = out[i];
        Spot &p = spots[i];
        p.found = o.s[6] > 0.5f;
        p.u = o.s[0];
        p.v = o.s[1];
        p.peak = o.s[2];
        p.floor = o.s[3];
        p.direct = o.s[4];
        p.total = o.s[5];
    }
    if (device)
        *device = "opencl: " + rt->device_name();
    return true;
}

} // namespace fringe::fsi
