// Page-aligned image memory and its recycler: alignment, reuse of a freed block by a request of
// the same size, the byte limit and the smallest kept block, trimming, and cv::Mat through
// create_aligned.
#include "core/aligned.hpp"

#include <opencv2/core.hpp>

#include <cstdint>
#include <cstring>
#include <thread>
#include <vector>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe::core;

namespace {

constexpr size_t kMiB = size_t(1) << 20;

int setup(void **) {
    page_cache_trim();
    set_page_cache_limits(64 * kMiB, kMiB);
    return 0;
}

bool aligned(const void *p) {
    return reinterpret_cast<std::uintptr_t>(p) % 4096 == 0;
}

void test_reuse_same_size(void **) {
    void *a = page_alloc(3 * kMiB + 5);
    assert_true(aligned(a));
    std::memset(a, 0xAB, 3 * kMiB + 5); // the whole block asked for is usable
    const auto s0 = page_cache_stats();
    page_free(a, 3 * kMiB + 5);
    assert_int_equal(page_cache_stats().kept_blocks, s0.kept_blocks + 1);
    // Same page-rounded size: the same block comes back, pages still mapped.
    void *b = page_alloc(3 * kMiB + 100);
    assert_ptr_equal(a, b);
    assert_int_equal(page_cache_stats().hits, s0.hits + 1);
    // Another size: not served from the kept block.
    void *c = page_alloc(2 * kMiB);
    assert_ptr_not_equal(c, b);
    assert_true(aligned(c));
    assert_int_equal(page_cache_stats().misses, s0.misses + 1);
    page_free(b, 3 * kMiB + 100);
    page_free(c, 2 * kMiB);
    assert_int_equal(page_cache_stats().kept_bytes, 5 * kMiB + 4096);
    page_cache_trim();
    assert_int_equal(page_cache_stats().kept_bytes, 0);
    assert_int_equal(page_cache_stats().kept_blocks, 0);
}

void test_limits(void **) {
    // Small blocks go straight back.
    void *s = page_alloc(100 * 1024);
    assert_true(aligned(s));
    page_free(s, 100 * 1024);
    assert_int_equal(page_cache_stats().kept_blocks, 0);
    // The limit: the oldest blocks are given back first.
    set_page_cache_limits(10 * kMiB, kMiB);
    std::vector<void *> p;
    for (int i = 0; i < 4; ++i)
        p.push_back(page_alloc(4 * kMiB));
    for (void *q : p)
        page_free(q, 4 * kMiB);
    auto st = page_cache_stats();
    assert_int_equal(st.kept_blocks, 2);
    assert_int_equal(st.kept_bytes, 8 * kMiB);
    // The newest two were kept: asking twice returns them, the third is fresh.
    void *a = page_alloc(4 * kMiB), *b = page_alloc(4 * kMiB);
    assert_true((a == p[2] && b == p[3]) || (a == p[3] && b == p[2]));
    assert_int_equal(page_cache_stats().kept_blocks, 0);
    page_free(a, 4 * kMiB);
    page_free(b, 4 * kMiB);
    // A block larger than the limit is never kept; lowering the limit trims at once.
    void *big = page_alloc(12 * kMiB);
    page_free(big, 12 * kMiB);
    assert_int_equal(page_cache_stats().kept_bytes, 8 * kMiB);
    set_page_cache_limits(5 * kMiB, kMiB);
    assert_int_equal(page_cache_stats().kept_bytes, 4 * kMiB);
    set_page_cache_limits(0, kMiB);
    assert_int_equal(page_cache_stats().kept_bytes, 0);
    page_free(nullptr, 4 * kMiB); // ignored
    set_page_cache_limits(64 * kMiB, kMiB);
}

void test_mats(void **) {
    const cv::Size sz(1920, 1200);
    const void *first = nullptr;
    for (int run = 0; run < 3; ++run) {
        cv::Mat m;
        create_aligned(m, sz, CV_32F);
        assert_true(aligned(m.data));
        assert_true(m.isContinuous());
        if (run == 0)
            first = m.data;
        else
            assert_ptr_equal(m.data, first); // the previous run's image, recycled
        m.setTo(cv::Scalar(run));
        cv::Mat alias = m; // shared: freed only when the last reference goes
        m.release();
        assert_float_equal(alias.at<float>(1199, 1919), static_cast<float>(run), 0.0f);
    }
    // Kept as it is when it already fits.
    cv::Mat m;
    create_aligned(m, sz, CV_8U);
    const void *d = m.data;
    create_aligned(m, sz, CV_8U);
    assert_ptr_equal(m.data, d);
}

void test_threads(void **) {
    // Allocations and frees from several threads at once: every block distinct while held.
    std::vector<std::thread> th;
    std::vector<int> bad(4, 0);
    for (int t = 0; t < 4; ++t)
        th.emplace_back([t, &bad] {
            for (int i = 0; i < 200; ++i) {
                const size_t n = (1 + (i + t) % 3) * kMiB;
                auto *p = static_cast<unsigned char *>(page_alloc(n));
                p[0] = static_cast<unsigned char>(t);
                p[n - 1] = static_cast<unsigned char>(i);
                std::this_thread::yield();
                bad[t] += p[0] != t || p[n - 1] != static_cast<unsigned char>(i);
                page_free(p, n);
            }
        });
    for (auto &x : th)
        x.join();
    for (int b : bad)
        assert_int_equal(b, 0);
    assert_true(page_cache_stats().kept_bytes <= 64 * kMiB);
}

} // namespace

int main() {
    const CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_reuse_same_size, setup),
        cmocka_unit_test_setup(test_limits, setup),
        cmocka_unit_test_setup(test_mats, setup),
        cmocka_unit_test_setup(test_threads, setup),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
