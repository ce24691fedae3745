// OpenCL platform selection, program builds and their binary cache.
#include "ocl/runtime.hpp"

#include "core/error.hpp"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <mutex>
#include <sstream>
#include <unistd.h>
#include <vector>

namespace fringe::ocl {

void check(cl_int err, const char *what) {
    if (err != CL_SUCCESS)
        throw Error(std::string("OpenCL: ") + what + " failed (error " + std::to_string(err) + ")");
}

namespace {
std::string device_info(cl_device_id d, cl_device_info what) {
    size_t n = 0;
    if (clGetDeviceInfo(d, what, 0, nullptr, &n) != CL_SUCCESS || n == 0)
        return "";
    std::string s(n, '\0');
    clGetDeviceInfo(d, what, n, s.data(), nullptr);
    while (!s.empty() && s.back() == '\0')
        s.pop_back();
    return s;
}
std::string platform_info(cl_platform_id p, cl_platform_info what) {
    size_t n = 0;
    if (clGetPlatformInfo(p, what, 0, nullptr, &n) != CL_SUCCESS || n == 0)
        return "";
    std::string s(n, '\0');
    clGetPlatformInfo(p, what, n, s.data(), nullptr);
    while (!s.empty() && s.back() == '\0')
        s.pop_back();
    return s;
}
std::uint64_t fnv1a(const std::string &s) {
    std::uint64_t h = 1469598103934665603ull;
    for (unsigned char c : s) {
        h ^= c;
        h *= 1099511628211ull;
    }
    return h;
}
std::filesystem::path cache_dir() {
    const char *xdg = std::getenv("XDG_CACHE_HOME");
    if (xdg && *xdg)
        return std::filesystem::path(xdg) / "fringe" / "ocl";
    const char *home = std::getenv("HOME");
    if (home && *home)
        return std::filesystem::path(home) / ".cache" / "fringe" / "ocl";
    return {};
}
} // namespace

Runtime *Runtime::get(std::string *why) {
    static std::once_flag once;
    static std::unique_ptr<Runtime> rt;
    static std::string reason;
    std::call_once(once, [] {
        std::unique_ptr<Runtime> r(new Runtime());
        try {
            if (r->init(&reason))
                rt = std::move(r);
        } catch (const std::exception &e) {
            reason = e.what();
        }
    });
    if (!rt && why)
        *why = reason;
    return rt.get();
}

bool Runtime::init(std::string *why) {
    cl_uint np = 0;
    if (clGetPlatformIDs(0, nullptr, &np) != CL_SUCCESS || np == 0) {
        *why = "no OpenCL platform found";
        return false;
    }
    std::vector<cl_platform_id> plats(np);
    clGetPlatformIDs(np, plats.data(), nullptr);
    // Prefer a GPU on any platform, then any device.
    for (cl_device_type type : {static_cast<cl_device_type>(CL_DEVICE_TYPE_GPU),
                                static_cast<cl_device_type>(CL_DEVICE_TYPE_ALL)}) {
        for (auto p : plats) {
            cl_uint nd = 0;
            if (clGetDeviceIDs(p, type, 0, nullptr, &nd) != CL_SUCCESS || nd == 0)
                continue;
            std::vector<cl_device_id> devs(nd);
            clGetDeviceIDs(p, type, nd, devs.data(), nullptr);
            platform_ = p;
            device_ = devs[0];
            break;
        }
        if (device_)
            break;
    }
    if (!device_) {
        *why = "no OpenCL device found";
        return false;
    }
    device_name_ = device_info(device_, CL_DEVICE_NAME);
    cl_int err = CL_SUCCESS;
    ctx_ = clCreateContext(nullptr, 1, &device_, nullptr, nullptr, &err);
    check(err, "clCreateContext");
    queue_ = clCreateCommandQueue(ctx_, device_, 0, &err);
    check(err, "clCreateCommandQueue");
    return true;
}

cl_program Runtime::build(const char *name, const std::string &src, const std::string &options,
                          std::string *origin) {
    cl_int err = CL_SUCCESS;
    const std::string key_text =
        src + "|" + options + "|" + platform_info(platform_, CL_PLATFORM_NAME) + "|" +
        platform_info(platform_, CL_PLATFORM_VERSION) + "|" + device_name_ + "|" +
        device_info(device_, CL_DEVICE_VERSION) + "|" + device_info(device_, CL_DRIVER_VERSION);
    char keybuf[32];
    std::snprintf(keybuf, sizeof keybuf, "%016llx",
                  static_cast<unsigned long long>(fnv1a(key_text)));
    const auto dir = cache_dir();
    const auto bin_path =
        dir.empty() ? std::filesystem::path() : dir / (std::string(keybuf) + ".bin");
    cl_program program = nullptr;
    // Cached binary first.
    if (!bin_path.empty()) {
        std::ifstream in(bin_path, std::ios::binary);
        if (in) {
            std::vector<unsigned char> bin((std::istreambuf_iterator<char>(in)),
                                           std::istreambuf_iterator<char>());
            const unsigned char *ptr = bin.data();
            const size_t len = bin.size();
            cl_int status = CL_SUCCESS;
            cl_program prog = bin.empty() ? nullptr
                                          : clCreateProgramWithBinary(ctx_, 1, &device_, &len, &ptr,
                                                                      &status, &err);
            if (prog && err == CL_SUCCESS && status == CL_SUCCESS &&
                clBuildProgram(prog, 1, &device_, options.c_str(), nullptr, nullptr) ==
                    CL_SUCCESS) {
                program = prog;
                *origin = "cache";
            } else if (prog) {
                clReleaseProgram(prog);
            }
        }
    }
    if (!program) {
        const char *s = src.c_str();
        program = clCreateProgramWithSource(ctx_, 1, &s, nullptr, &err);
        check(err, "clCreateProgramWithSource");
        if (clBuildProgram(program, 1, &device_, options.c_str(), nullptr, nullptr) != CL_SUCCESS) {
            size_t n = 0;
            clGetProgramBuildInfo(program, device_, CL_PROGRAM_BUILD_LOG, 0, nullptr, &n);
            std::string log(n, '\0');
            clGetProgramBuildInfo(program, device_, CL_PROGRAM_BUILD_LOG, n, log.data(), nullptr);
            clReleaseProgram(program);
            throw Error(std::string("OpenCL: building the ") + name + " kernels failed: " + log);
        }
        *origin = "built";
        size_t bsize = 0;
        if (!bin_path.empty() &&
            clGetProgramInfo(program, CL_PROGRAM_BINARY_SIZES, sizeof bsize, &bsize, nullptr) ==
                CL_SUCCESS &&
            bsize > 0) {
            std::vector<unsigned char> bin(bsize);
            unsigned char *ptr = bin.data();
            if (clGetProgramInfo(program, CL_PROGRAM_BINARIES, sizeof ptr, &ptr, nullptr) ==
                CL_SUCCESS) {
                std::error_code ec;
                std::filesystem::create_directories(dir, ec);
                // Write then rename, so a concurrent reader never sees half a binary.
                const auto tmp = bin_path.string() + ".tmp" + std::to_string(getpid());
                std::ofstream out(tmp, std::ios::binary);
                out.write(reinterpret_cast<const char *>(bin.data()),
                          static_cast<std::streamsize>(bin.size()));
                out.close();
                if (out)
                    std::filesystem::rename(tmp, bin_path, ec);
                else
                    std::filesystem::remove(tmp, ec);
            }
        }
    }
    return program;
}

cl_program Runtime::program(const char *name, const char *source, const std::string &options,
                            std::string *origin) {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto &p : programs_)
        if (p.source == source && p.options == options) {
            if (origin)
                *origin = p.origin;
            return p.program;
        }
    std::string how;
    cl_program prog = build(name, source, options, &how);
    programs_.push_back({source, options, how, prog});
    if (origin)
        *origin = how;
    return prog;
}

cl_kernel Runtime::kernel(const char *name, const char *source, const std::string &options,
                          const char *kernel) {
    cl_program prog = program(name, source, options);
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto &k : kernels_)
        if (k.program == prog && k.name == kernel)
            return k.k;
    cl_int err = CL_SUCCESS;
    cl_kernel k = clCreateKernel(prog, kernel, &err);
    check(err, kernel);
    kernels_.push_back({prog, kernel, k});
    return k;
}

void wrap_host(Runtime &rt, Buffer &b, void *host, size_t bytes, Access access, const char *what) {
    const cl_mem_flags flags = access == Access::ReadOnly    ? CL_MEM_READ_ONLY
                               : access == Access::WriteOnly ? CL_MEM_WRITE_ONLY
                                                             : CL_MEM_READ_WRITE;
    cl_int err = CL_SUCCESS;
    b.mem = clCreateBuffer(rt.context(), flags | CL_MEM_USE_HOST_PTR, bytes, host, &err);
    check(err, what);
}

void copy_input(Runtime &rt, Buffer &b, const void *host, size_t bytes, const char *what) {
    cl_int err = CL_SUCCESS;
    b.mem = clCreateBuffer(rt.context(), CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, bytes,
                           const_cast<void *>(host), &err);
    check(err, what);
}

Runtime::~Runtime() {
    for (auto &k : kernels_)
        clReleaseKernel(k.k);
    for (auto &p : programs_)
        clReleaseProgram(p.program);
    if (queue_)
        clReleaseCommandQueue(queue_);
    if (ctx_)
        clReleaseContext(ctx_);
}

} // namespace fringe::ocl
