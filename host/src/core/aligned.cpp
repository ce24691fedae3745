// Page-aligned cv::Mat allocator and the recycler of large blocks behind it.
#include "core/aligned.hpp"

#include <sys/mman.h>

#include <cstdint>
#include <cstdlib>
#include <deque>
#include <mutex>
#include <new>

namespace fringe::core {

namespace {
constexpr size_t kPage = 4096;

size_t round_pages(size_t bytes) {
    if (bytes > SIZE_MAX - (kPage - 1))
        throw std::bad_alloc();
    return bytes == 0 ? kPage : (bytes + kPage - 1) / kPage * kPage;
}

// Kept blocks, oldest first. A block's size is its page-rounded size.
struct Recycler {
    struct Block {
        void *p;
        size_t size;
    };
    std::mutex mu;
    std::deque<Block> kept;
    size_t kept_bytes = 0;
    size_t limit = size_t(256) << 20;
    size_t min_block = size_t(1) << 20;
    unsigned long hits = 0, misses = 0;

    // Gives back the oldest blocks until `room` more bytes fit under the limit. Called with mu
    // held.
    void make_room(size_t room) {
        while (!kept.empty() && kept_bytes + room > limit) {
            std::free(kept.front().p);
            kept_bytes -= kept.front().size;
            kept.pop_front();
        }
    }
};

Recycler &recycler() {
    static Recycler *r = new Recycler; // never destroyed: blocks may be freed during exit
    return *r;
}

class PageAllocator : public cv::MatAllocator {
  public:
    cv::UMatData *allocate(int dims, const int *sizes, int type, void *data0, size_t *step,
                           cv::AccessFlag, cv::UMatUsageFlags) const override {
        size_t total = CV_ELEM_SIZE(type);
        for (int i = dims - 1; i >= 0; --i) {
            if (step) {
                if (data0 && step[i] != cv::Mat::AUTO_STEP)
                    total = step[i];
                else
                    step[i] = total;
            }
            total *= static_cast<size_t>(sizes[i]);
        }
        auto *u = new cv::UMatData(this);
        u->size = total;
        if (data0) {
            u->data = u->origdata = static_cast<uchar *>(data0);
            u->flags |= cv::UMatData::USER_ALLOCATED;
        } else {
            try {
                u->data = u->origdata = static_cast<uchar *>(page_alloc(total));
            } catch (...) {
                delete u;
                throw;
            }
        }
        return u;
    }
    bool allocate(cv::UMatData *u, cv::AccessFlag, cv::UMatUsageFlags) const override {
        return u != nullptr;
    }
    void deallocate(cv::UMatData *u) const override {
        if (!u)
            return;
        if (!(u->flags & cv::UMatData::USER_ALLOCATED))
            page_free(u->origdata, u->size);
        delete u;
    }
};
} // namespace

void *page_alloc(size_t bytes) {
    const size_t size = round_pages(bytes);
    Recycler &r = recycler();
    {
        std::lock_guard<std::mutex> lock(r.mu);
        // Newest first: its pages are the likeliest still in the caches.
        for (auto it = r.kept.rbegin(); it != r.kept.rend(); ++it)
            if (it->size == size) {
                void *p = it->p;
                r.kept_bytes -= size;
                r.kept.erase(std::next(it).base());
                ++r.hits;
                return p;
            }
        ++r.misses;
    }
    void *p = nullptr;
    if (posix_memalign(&p, kPage, size) != 0) {
        // Kept blocks are memory the system could use: give them back and try once more.
        page_cache_trim();
        if (posix_memalign(&p, kPage, size) != 0)
            throw std::bad_alloc();
    }
#ifdef MADV_HUGEPAGE
    if (size >= (size_t(2) << 20))
        madvise(p, size, MADV_HUGEPAGE); // advice only: failure changes nothing
#endif
    return p;
}

void page_free(void *p, size_t bytes) {
    if (!p)
        return;
    const size_t size = round_pages(bytes);
    Recycler &r = recycler();
    std::lock_guard<std::mutex> lock(r.mu);
    if (size < r.min_block || size > r.limit) {
        std::free(p);
        return;
    }
    r.make_room(size);
    r.kept.push_back({p, size});
    r.kept_bytes += size;
}

void set_page_cache_limits(size_t limit, size_t min_block) {
    Recycler &r = recycler();
    std::lock_guard<std::mutex> lock(r.mu);
    r.limit = limit;
    r.min_block = min_block;
    r.make_room(0);
}

PageCacheStats page_cache_stats() {
    Recycler &r = recycler();
    std::lock_guard<std::mutex> lock(r.mu);
    PageCacheStats s;
    s.kept_bytes = r.kept_bytes;
    s.kept_blocks = r.kept.size();
    s.hits = r.hits;
    s.misses = r.misses;
    return s;
}

void page_cache_trim() {
    Recycler &r = recycler();
    std::lock_guard<std::mutex> lock(r.mu);
    for (const auto &b : r.kept)
        std::free(b.p);
    r.kept.clear();
    r.kept_bytes = 0;
}

cv::MatAllocator *page_allocator() {
    static PageAllocator a;
    return &a;
}

void create_aligned(cv::Mat &m, cv::Size size, int type) {
    if (!m.empty() && m.size() == size && m.type() == type && m.isContinuous() &&
        reinterpret_cast<std::uintptr_t>(m.data) % 4096 == 0)
        return;
    m.release();
    m.allocator = page_allocator();
    m.create(size, type);
}

} // namespace fringe::core
