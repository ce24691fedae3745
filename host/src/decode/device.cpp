// The --device words (device.hpp).
#include "decode/device.hpp"

#include "core/error.hpp"

namespace fringe::decode {

const char *device_words() {
    return "auto, opencl, cpu-ref (or cpu)";
}

Device parse_device(const std::string &word, const std::string &where) {
    if (word == "auto")
        return Device::Auto;
    if (word == "opencl")
        return Device::OpenCL;
    if (word == "cpu-ref" || word == "cpu")
        return Device::CpuRef;
    throw Error(where + ": device '" + word + "' is not one of " + device_words());
}

} // namespace fringe::decode
