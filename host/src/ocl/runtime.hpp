// The OpenCL runtime of the decoder: one platform/device/context/queue and one built program per
// process, found through the ICD loader. Program binaries are cached across runs under
// $XDG_CACHE_HOME/fringe/ocl (or ~/.cache/fringe/ocl), keyed by a hash of the source, the
// platform and the device (name, version, driver), where the platform returns binaries.
#pragma once

#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>

#include <mutex>
#include <string>
#include <vector>

namespace fringe::ocl {

class Runtime {
  public:
    // The process-wide runtime, or nullptr when no usable OpenCL device exists (then `why`
    // receives the reason). The first call builds the program; later calls reuse it.
    static Runtime *get(std::string *why = nullptr);

    cl_context context() const { return ctx_; }
    cl_command_queue queue() const { return queue_; }
    cl_kernel kernel(const char *name); // cached per name; throws fringe::Error if missing
    // A kernel of the program built with extra -D definitions (a layout known at build time,
    // so loops unroll and coefficients fold); built once per definitions string and cached
    // on disk like the main program.
    cl_kernel specialized_kernel(const std::string &defines, const char *name);
    const std::string &device_name() const { return device_name_; }
    // "built" (compiled from source this run) or "cache" (binary loaded from the cache).
    const std::string &program_origin() const { return origin_; }

    ~Runtime();

  private:
    Runtime() = default;
    bool init(std::string *why);
    cl_program build(const std::string &defines, std::string *origin);
    std::mutex mutex_;
    cl_platform_id platform_ = nullptr;
    cl_device_id device_ = nullptr;
    cl_context ctx_ = nullptr;
    cl_command_queue queue_ = nullptr;
    cl_program program_ = nullptr;
    std::string device_name_, origin_;
    struct Named {
        std::string name;
        cl_kernel k;
    };
    std::vector<Named> kernels_, special_;
    std::vector<cl_program> special_programs_;
};

// Throws fringe::Error with the call name and the OpenCL error code when err != CL_SUCCESS.
void check(cl_int err, const char *what);

} // namespace fringe::ocl
