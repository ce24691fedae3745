// The generic OpenCL runtime: a program from source and -D definitions, built once per process
// and cached as a binary on disk; a build failure names the program; the kernels of two programs
// share the one context and queue. Skips where there is no OpenCL device.
#include "core/error.hpp"
#include "ocl/runtime.hpp"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;

namespace {
std::string g_cache;

const char kSource[] = "__kernel void put(__global int *out) { out[get_global_id(0)] = VALUE; }\n";
const char kBroken[] = "__kernel void put(__global int *out) { out[0] = ; }\n";

ocl::Runtime *runtime() {
    std::string why;
    ocl::Runtime *rt = ocl::Runtime::get(&why);
    if (!rt)
        std::printf("no OpenCL device (%s): skipped\n", why.c_str());
    return rt;
}

size_t cached_binaries() {
    size_t n = 0;
    std::error_code ec;
    for (const auto &e : std::filesystem::directory_iterator(g_cache + "/fringe/ocl", ec))
        n += e.path().extension() == ".bin";
    return n;
}

// Runs kernel `put` of the program built with `options` on 4 items; returns out[3].
int run_put(ocl::Runtime &rt, const std::string &options) {
    int out[4] = {0, 0, 0, 0};
    ocl::Buffer b;
    ocl::wrap_host(rt, b, out, sizeof out, ocl::Access::WriteOnly, "clCreateBuffer");
    cl_kernel k = rt.kernel("test", kSource, options, "put");
    ocl::set_arg_mem(k, 0, b);
    const size_t global = 4;
    ocl::check(
        clEnqueueNDRangeKernel(rt.queue(), k, 1, nullptr, &global, nullptr, 0, nullptr, nullptr),
        "clEnqueueNDRangeKernel");
    ocl::check(
        clEnqueueReadBuffer(rt.queue(), b.mem, CL_TRUE, 0, sizeof out, out, 0, nullptr, nullptr),
        "clEnqueueReadBuffer");
    return out[3];
}

void program_from_source_and_defines(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    const size_t before = cached_binaries();
    std::string origin;
    cl_program p7 = rt->program("test", kSource, "-DVALUE=7", &origin);
    assert_string_equal(origin.c_str(), "built"); // a fresh cache: compiled here
    assert_true(rt->program("test", kSource, "-DVALUE=7", &origin) == p7);
    cl_program p9 = rt->program("test", kSource, "-DVALUE=9");
    assert_true(p9 != p7);
    assert_int_equal(run_put(*rt, "-DVALUE=7"), 7);
    assert_int_equal(run_put(*rt, "-DVALUE=9"), 9);
    // The same kernel object on the second request.
    assert_true(rt->kernel("test", kSource, "-DVALUE=7", "put") ==
                rt->kernel("test", kSource, "-DVALUE=7", "put"));
    std::printf("%zu cached binaries after two builds (%zu before)\n", cached_binaries(), before);
    assert_int_equal(cached_binaries(), before + 2);
}

void build_failure_names_the_program(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    bool threw = false;
    try {
        rt->program("broken", kBroken, "");
    } catch (const Error &e) {
        threw = true;
        std::printf("%.120s\n", e.what());
        assert_non_null(std::strstr(e.what(), "building the broken kernels failed"));
    }
    assert_true(threw);
}

void unknown_kernel_is_an_error(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    bool threw = false;
    try {
        rt->kernel("test", kSource, "-DVALUE=7", "no_such_kernel");
    } catch (const Error &e) {
        threw = true;
        assert_non_null(std::strstr(e.what(), "no_such_kernel"));
    }
    assert_true(threw);
}

} // namespace

int main() {
    // A private cache, so that the first build is a build.
    char tmpl[] = "/tmp/fringe-ocl-runtime-XXXXXX";
    const char *dir = mkdtemp(tmpl);
    if (!dir) {
        std::printf("mkdtemp failed\n");
        return 1;
    }
    g_cache = dir;
    const char *home = std::getenv("HOME");
    if (home && !std::getenv("POCL_CACHE_DIR") && !std::getenv("XDG_CACHE_HOME"))
        setenv("POCL_CACHE_DIR", (std::string(home) + "/.cache/pocl").c_str(), 1);
    setenv("XDG_CACHE_HOME", dir, 1);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(program_from_source_and_defines),
        cmocka_unit_test(build_failure_names_the_program),
        cmocka_unit_test(unknown_kernel_is_an_error),
    };
    const int rc = cmocka_run_group_tests_name("ocl_runtime", tests, nullptr, nullptr);
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
    return rc;
}
