// Page-aligned cv::Mat allocator.
#include "core/aligned.hpp"

#include <cstdint>
#include <cstdlib>
#include <new>

namespace fringe::core {

namespace {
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
            void *p = nullptr;
            if (posix_memalign(&p, 4096, total ? total : 1) != 0) {
                delete u;
                throw std::bad_alloc();
            }
            u->data = u->origdata = static_cast<uchar *>(p);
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
            std::free(u->origdata);
        delete u;
    }
};
} // namespace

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
