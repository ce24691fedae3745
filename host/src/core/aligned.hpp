// Page-aligned image memory: cv::Mat buffers that OpenCL devices can map without copying (their
// base-address alignment is at most a page).
#pragma once

#include <opencv2/core.hpp>

namespace fringe::core {

// An allocator whose buffers start on a 4096-byte boundary (cv::Mat::allocator).
cv::MatAllocator *page_allocator();
// (Re)creates `m` with the size and type, page-aligned (keeps it when it already is).
void create_aligned(cv::Mat &m, cv::Size size, int type);

} // namespace fringe::core
