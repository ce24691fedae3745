// Control socket command `reset-controller`: a hardware reset through NRST, for a controller
// that stopped answering (daemon README).
#include "daemon/command.hpp"
#include "daemon/daemon.hpp"
#include "daemon/log.hpp"
#include "daemon/reply.hpp"
#include "gpio/gpio.hpp"

using nlohmann::json;
using namespace fringe;
using namespace fringe::daemon;

namespace {

json reset_controller(Daemon &d, const Call &) {
    if (!d.lines())
        return refusal("no gpio lines configured" +
                       (d.gpio_error().empty() ? std::string() : ": " + d.gpio_error()));
    try {
        gpio::reset_controller(*d.lines());
    } catch (const std::exception &e) {
        return refusal(e.what());
    }
    log(kWarning, "controller reset through NRST");
    return reply();
}

Registration reg({"reset-controller", true, std::nullopt, reset_controller});

} // namespace
