// Page-aligned image memory: cv::Mat buffers that OpenCL devices can map without copying (their
// base-address alignment is at most a page), recycled between scans.
//
// Why recycled: every scan asks for the same few large images (the frame stack, the decoder's
// outputs). Fresh memory from the system costs one page fault per 4 KiB page on first touch,
// and in a VM or on a Pi that costs more than decoding the page. Freed blocks of 1 MiB and more
// are therefore kept (up to a byte limit, oldest given back first) and handed out again to a
// request of the same page-rounded size, already mapped.
#pragma once

#include <opencv2/core.hpp>

#include <cstddef>

namespace fringe::core {

// An allocator whose buffers start on a 4096-byte boundary (cv::Mat::allocator), from
// page_alloc.
cv::MatAllocator *page_allocator();
// (Re)creates `m` with the size and type, page-aligned (keeps it when it already is).
void create_aligned(cv::Mat &m, cv::Size size, int type);

// A block of at least `bytes` (rounded up to whole pages), page-aligned; a recycled block of
// the same rounded size where one is kept. Throws std::bad_alloc when there is no memory.
// Blocks of 2 MiB and more are advised as transparent huge pages when fresh.
void *page_alloc(size_t bytes);
// Gives back a block of page_alloc (`bytes` as asked); null is ignored.
void page_free(void *p, size_t bytes);

// What the recycler keeps: blocks below `min_block` bytes go straight back to the system, and
// at most `limit` bytes are kept (0 keeps nothing). The defaults are 1 MiB and 256 MiB: a
// 1920x1200 scan asks for about 70 MB of such blocks (frames and the decoder's images).
void set_page_cache_limits(size_t limit, size_t min_block = size_t(1) << 20);
struct PageCacheStats {
    size_t kept_bytes = 0, kept_blocks = 0;
    unsigned long hits = 0, misses = 0; // requests served from kept blocks / from the system
};
PageCacheStats page_cache_stats();
// Gives every kept block back to the system.
void page_cache_trim();

} // namespace fringe::core
