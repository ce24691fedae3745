// The process's OpenCL runtime: one platform/device/context/queue, found through the ICD loader,
// and the programs its clients build from their OpenCL C source and options. Every program is
// built once per process, and its binary is cached across runs under
// $XDG_CACHE_HOME/fringe/ocl (or ~/.cache/fringe/ocl), keyed by a hash of the source, the
// options, the platform and the device (name, version, driver), where the platform returns
// binaries. Clients: the decode kernels (decode/ocl_decode.*) and the FSI transform
// (fsi/fsi_ocl.cpp); this module knows none of them.
#pragma once

#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>

#include <cstddef>
#include <mutex>
#include <string>
#include <vector>

namespace fringe::ocl {

// Throws fringe::Error with the call name and the OpenCL error code when err != CL_SUCCESS.
void check(cl_int err, const char *what);

class Runtime {
  public:
    // The process-wide runtime, or nullptr when no usable OpenCL device exists (then `why`
    // receives the reason). Builds no program.
    static Runtime *get(std::string *why = nullptr);

    cl_context context() const { return ctx_; }
    cl_command_queue queue() const { return queue_; }
    cl_device_id device() const { return device_; }
    const std::string &device_name() const { return device_name_; }

    // The program of `source` (OpenCL C, NUL-terminated, static storage) built with `options`
    // (compiler options and -D definitions, exactly as passed to clBuildProgram): built once per
    // (source, options) and process, from the binary cache where it holds one. `name` names the
    // program in errors ("building the <name> kernels failed: <log>"). `origin` receives
    // "built" (compiled from source by this process) or "cache" (binary loaded from the cache).
    // Thread-safe; throws fringe::Error when the build fails.
    cl_program program(const char *name, const char *source, const std::string &options,
                       std::string *origin = nullptr);
    // Kernel `kernel` of program(name, source, options), created once and shared: callers that
    // set its arguments must not run it from two threads at once.
    cl_kernel kernel(const char *name, const char *source, const std::string &options,
                     const char *kernel);

    ~Runtime();
    Runtime(const Runtime &) = delete;
    Runtime &operator=(const Runtime &) = delete;

  private:
    Runtime() = default;
    bool init(std::string *why);
    cl_program build(const char *name, const std::string &source, const std::string &options,
                     std::string *origin);
    std::mutex mutex_;
    cl_platform_id platform_ = nullptr;
    cl_device_id device_ = nullptr;
    cl_context ctx_ = nullptr;
    cl_command_queue queue_ = nullptr;
    std::string device_name_;
    struct Built {
        const char *source;
        std::string options, origin;
        cl_program program;
    };
    struct Named {
        cl_program program;
        std::string name;
        cl_kernel k;
    };
    std::vector<Built> programs_;
    std::vector<Named> kernels_;
};

// A device buffer, released with its owner.
struct Buffer {
    cl_mem mem = nullptr;
    Buffer() = default;
    Buffer(const Buffer &) = delete;
    Buffer &operator=(const Buffer &) = delete;
    ~Buffer() {
        if (mem)
            clReleaseMemObject(mem);
    }
};

enum class Access { ReadOnly, WriteOnly, ReadWrite };
// A buffer over `bytes` of host memory that outlives it (CL_MEM_USE_HOST_PTR: no copy where the
// device shares host memory). Throws fringe::Error naming `what` on failure.
void wrap_host(Runtime &rt, Buffer &b, void *host, size_t bytes, Access access, const char *what);
inline void wrap_input(Runtime &rt, Buffer &b, const void *host, size_t bytes, const char *what) {
    wrap_host(rt, b, const_cast<void *>(host), bytes, Access::ReadOnly, what);
}
// A read-only device copy of `bytes` of host memory (CL_MEM_COPY_HOST_PTR).
void copy_input(Runtime &rt, Buffer &b, const void *host, size_t bytes, const char *what);

// Kernel arguments.
template <typename T> void set_arg(cl_kernel k, cl_uint i, const T &v) {
    check(clSetKernelArg(k, i, sizeof(T), &v), "clSetKernelArg");
}
// A buffer argument; an empty buffer passes a null pointer.
inline void set_arg_mem(cl_kernel k, cl_uint i, const Buffer &b) {
    check(clSetKernelArg(k, i, sizeof(cl_mem), b.mem ? &b.mem : nullptr), "clSetKernelArg");
}

} // namespace fringe::ocl
