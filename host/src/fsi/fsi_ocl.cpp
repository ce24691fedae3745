// The OpenCL half of the FSI decoder: a small runtime of its own (first GPU or CPU device of the
// first platform that has one), one program per grid shape and coefficient type (built ahead by
// prepare_opencl or on first use), and the chunked launch of fsi_transform_vec (power-of-two
// grids) or fsi_transform with progress.
#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>

#include "core/error.hpp"
#include "fsi/accumulator.hpp"
#include "fsi/decode.hpp"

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

void check(cl_int err, const char *what) {
    if (err != CL_SUCCESS)
        throw Error(std::string("fsi OpenCL: ") + what + " failed (error " + std::to_string(err) +
                    ")");
}

struct Runtime {
    cl_device_id device = nullptr;
    cl_context ctx = nullptr;
    cl_command_queue queue = nullptr;
    std::string name, why;
    std::map<std::string, cl_program> programs;
    std::mutex mu;

    bool init() {
        cl_uint np = 0;
        if (clGetPlatformIDs(0, nullptr, &np) != CL_SUCCESS || np == 0) {
            why = "no OpenCL platform";
            return false;
        }
        std::vector<cl_platform_id> plats(np);
        clGetPlatformIDs(np, plats.data(), nullptr);
        const cl_device_type types[2] = {CL_DEVICE_TYPE_GPU, CL_DEVICE_TYPE_ALL};
        for (cl_device_type type : types) {
            for (cl_platform_id p : plats) {
                cl_uint nd = 0;
                if (clGetDeviceIDs(p, type, 1, &device, &nd) == CL_SUCCESS && nd > 0)
                    goto found;
            }
        }
        why = "no OpenCL device";
        return false;
    found:
        cl_int err;
        ctx = clCreateContext(nullptr, 1, &device, nullptr, nullptr, &err);
        if (err != CL_SUCCESS) {
            why = "clCreateContext failed (" + std::to_string(err) + ")";
            return false;
        }
        queue = clCreateCommandQueue(ctx, device, 0, &err);
        if (err != CL_SUCCESS) {
            why = "clCreateCommandQueue failed (" + std::to_string(err) + ")";
            return false;
        }
        char buf[256] = {0};
        clGetDeviceInfo(device, CL_DEVICE_NAME, sizeof buf - 1, buf, nullptr);
        name = buf;
        return true;
    }

    cl_program program(const std::string &opts) {
        std::lock_guard<std::mutex> lock(mu);
        auto it = programs.find(opts);
        if (it != programs.end())
            return it->second;
        cl_int err;
        const char *srcp = fringe_cl_fsi;
        cl_program p = clCreateProgramWithSource(ctx, 1, &srcp, nullptr, &err);
        check(err, "clCreateProgramWithSource");
        err = clBuildProgram(p, 1, &device, opts.c_str(), nullptr, nullptr);
        if (err != CL_SUCCESS) {
            size_t n = 0;
            clGetProgramBuildInfo(p, device, CL_PROGRAM_BUILD_LOG, 0, nullptr, &n);
            std::string log(n, '\0');
            clGetProgramBuildInfo(p, device, CL_PROGRAM_BUILD_LOG, n, log.data(), nullptr);
            clReleaseProgram(p);
            throw Error("fsi OpenCL: kernel build failed: " + log.substr(0, 400));
        }
        programs[opts] = p;
        return p;
    }
};

Runtime *runtime(std::string *why) {
    static std::once_flag once;
    static std::unique_ptr<Runtime> rt;
    static bool ok = false;
    std::call_once(once, [] {
        rt = std::make_unique<Runtime>();
        ok = rt->init();
    });
    if (!ok) {
        if (why)
            *why = rt->why;
        return nullptr;
    }
    return rt.get();
}

struct Mem {
    cl_mem m = nullptr;
    ~Mem() {
        if (m)
            clReleaseMemObject(m);
    }
};
struct Kern {
    cl_kernel k = nullptr;
    ~Kern() {
        if (k)
            clReleaseKernel(k);
    }
};

cl_mem buffer(cl_context ctx, size_t bytes, const void *host, bool read_only) {
    cl_int err;
    cl_mem m = clCreateBuffer(
        ctx, (read_only ? CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR : CL_MEM_WRITE_ONLY), bytes,
        read_only ? const_cast<void *>(host) : nullptr, &err);
    check(err, "clCreateBuffer");
    return m;
}
std::string build_options(const FsiSet &s, int bits) {
    return "-cl-fast-relaxed-math -DGW=" + std::to_string(s.grid_w) +
           " -DGH=" + std::to_string(s.grid_h) + " -DCOEF_T=" + (bits == 8 ? "short" : "int") +
           " -DLOCAL=" + (s.method == Method::Local ? "1" : "0") +
           " -DVW=" + std::to_string(kLanes) + " -DTWX_INIT=" + twiddle_init(s.grid_w) +
           " -DTWY_INIT=" + twiddle_init(s.grid_h);
}

// Input buffer over host memory that outlives it (read only, no copy).
cl_mem host_buffer(cl_context ctx, size_t bytes, const void *host) {
    cl_int err;
    cl_mem m = clCreateBuffer(ctx, CL_MEM_READ_ONLY | CL_MEM_USE_HOST_PTR, bytes,
                              const_cast<void *>(host), &err);
    check(err, "clCreateBuffer");
    return m;
}
} // namespace

void prepare_opencl(const FsiSet &s, int bits) {
    Runtime *rt = runtime(nullptr);
    if (rt && s.planes() <= kMaxKernelCells)
        rt->program(build_options(s, bits));
}

bool transform_opencl(const FsiSet &s, const Spectra &sp, const PixelGeometry &geo,
                      const FsiParams &prm, std::vector<Spot> &spots, std::string *device,
                      const Progress &progress) {
    std::string why;
    Runtime *rt = runtime(&why);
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
    const std::string opts = build_options(s, sp.bits);
    cl_program prog = rt->program(opts);
    // Power-of-two grids: kLanes pixels per work-item in vector lanes; otherwise one pixel each.
    const auto pow2 = [](int n) { return n >= 2 && (n & (n - 1)) == 0; };
    const bool vec = pow2(s.grid_w) && pow2(s.grid_h);
    const int lanes = vec ? kLanes : 1;
    Kern k;
    cl_int err;
    k.k = clCreateKernel(prog, vec ? "fsi_transform_vec" : "fsi_transform", &err);
    check(err, "clCreateKernel");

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

    Mem coef, srcb, lineb, coarseb, cellsb, outb;
    {
        // The coefficients are the bulk of the memory: use them in place, no device copy.
        const void *host = sp.bits == 8 ? static_cast<const void *>(sp.c16.data())
                                        : static_cast<const void *>(sp.c32.data());
        const size_t bytes = sp.bits == 8 ? sp.c16.size() * 2 : sp.c32.size() * 4;
        coef.m = clCreateBuffer(rt->ctx, CL_MEM_READ_ONLY | CL_MEM_USE_HOST_PTR, bytes,
                                const_cast<void *>(host), &err);
        check(err, "clCreateBuffer");
    }
    srcb.m = buffer(rt->ctx, src.size() * sizeof(cl_int4), src.data(), true);
    // Per-pixel inputs and the output in place in host memory (no copies).
    const cv::Mat line = geo.line.isContinuous() ? geo.line : geo.line.clone();
    lineb.m = host_buffer(rt->ctx, line.total() * sizeof(cl_float4), line.data);
    const cv::Mat &g2 = local ? geo.coarse : geo.cells;
    const cv::Mat c2 = g2.isContinuous() ? g2 : g2.clone();
    if (local) {
        coarseb.m = host_buffer(rt->ctx, c2.total() * sizeof(cl_float2), c2.data);
        cellsb.m = buffer(rt->ctx, sizeof(cl_float2), dummy.data(), true);
    } else {
        coarseb.m = buffer(rt->ctx, sizeof(cl_float2), dummy.data(), true);
        cellsb.m = host_buffer(rt->ctx, c2.total() * sizeof(cl_float2), c2.data);
    }
    // Zero-filled here: first touches of fresh pages inside the kernel measured slower.
    const size_t nout = static_cast<size_t>(npix);
    std::vector<cl_float8> outv;
    outv.reserve(nout);
    advise_huge_pages(outv.data(), nout * sizeof(cl_float8));
    outv.resize(nout);
    cl_float8 *const out = outv.data();
    outb.m = clCreateBuffer(rt->ctx, CL_MEM_WRITE_ONLY | CL_MEM_USE_HOST_PTR,
                            nout * sizeof(cl_float8), out, &err);
    check(err, "clCreateBuffer");

    const cl_float4 gp = {
        {float(s.region.x), float(s.region.y), float(s.block), 0.5f * float(s.block - 1)}};
    const cl_int rcw = s.region.width / s.block, rch = s.region.height / s.block;
    const cl_float band = float(prm.epipolar_band);
    const cl_int win = prm.window;
    const cl_int est = static_cast<cl_int>(prm.estimator);
    const cl_int np = npix;
    int a = 0;
    check(clSetKernelArg(k.k, a++, sizeof(cl_mem), &coef.m), "clSetKernelArg");
    check(clSetKernelArg(k.k, a++, sizeof(cl_int), &np), "clSetKernelArg");
    check(clSetKernelArg(k.k, a++, sizeof(cl_mem), &srcb.m), "clSetKernelArg");
    check(clSetKernelArg(k.k, a++, sizeof(cl_mem), &lineb.m), "clSetKernelArg");
    check(clSetKernelArg(k.k, a++, sizeof(cl_mem), &coarseb.m), "clSetKernelArg");
    check(clSetKernelArg(k.k, a++, sizeof(cl_mem), &cellsb.m), "clSetKernelArg");
    check(clSetKernelArg(k.k, a++, sizeof(cl_float4), &gp), "clSetKernelArg");
    check(clSetKernelArg(k.k, a++, sizeof(cl_int), &rcw), "clSetKernelArg");
    check(clSetKernelArg(k.k, a++, sizeof(cl_int), &rch), "clSetKernelArg");
    check(clSetKernelArg(k.k, a++, sizeof(cl_float), &band), "clSetKernelArg");
    check(clSetKernelArg(k.k, a++, sizeof(cl_int), &win), "clSetKernelArg");
    check(clSetKernelArg(k.k, a++, sizeof(cl_int), &est), "clSetKernelArg");
    const int first_arg = a++;
    a++; // end
    check(clSetKernelArg(k.k, a++, sizeof(cl_mem), &outb.m), "clSetKernelArg");

    const int chunks = 16;
    // Chunks of whole vector groups (aligned loads).
    const int align = lanes * static_cast<int>(kWorkGroup);
    const int per = ((npix + chunks - 1) / chunks + align - 1) / align * align;
    for (int first = 0; first < npix; first += per) {
        const cl_int f = first;
        check(clSetKernelArg(k.k, first_arg, sizeof(cl_int), &f), "clSetKernelArg");
        // A small work-group keeps the per-item private arrays (a few KiB each) within the
        // CPU device's stack; the global size is rounded up and the kernel skips the tail.
        const size_t n = static_cast<size_t>(std::min(per, npix - first));
        const size_t items = (n + lanes - 1) / lanes;
        const size_t lsz = kWorkGroup, gsz = (items + lsz - 1) / lsz * lsz;
        const cl_int e = first + static_cast<cl_int>(n);
        check(clSetKernelArg(k.k, first_arg + 1, sizeof(cl_int), &e), "clSetKernelArg");
        check(clEnqueueNDRangeKernel(rt->queue, k.k, 1, nullptr, &gsz, &lsz, 0, nullptr, nullptr),
              "clEnqueueNDRangeKernel");
        check(clFinish(rt->queue), "clFinish");
        if (progress)
            progress("transform", first + static_cast<long>(n), npix);
    }
    // Mapping makes the kernel's writes visible in `out` (in place on a CPU device).
    void *mapped = clEnqueueMapBuffer(rt->queue, outb.m, CL_TRUE, CL_MAP_READ, 0,
                                      nout * sizeof(cl_float8), 0, nullptr, nullptr, &err);
    check(err, "clEnqueueMapBuffer");
    if (mapped != out)
        std::copy_n(static_cast<const cl_float8 *>(mapped), nout, out);
    check(clEnqueueUnmapMemObject(rt->queue, outb.m, mapped, 0, nullptr, nullptr),
          "clEnqueueUnmapMemObject");
    check(clFinish(rt->queue), "clFinish");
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
        *device = "opencl: " + rt->name;
    return true;
}

} // namespace fringe::fsi
