// Control socket commands about the running job: watch, cancel, result (daemon README).
#include "daemon/command.hpp"
#include "daemon/daemon.hpp"
#include "daemon/reply.hpp"
#include "daemon/transport.hpp"

using nlohmann::json;
using namespace fringe::daemon;

namespace {

// Not final: the connection gets every progress and final line of every job from now on.
json watch(Daemon &d, const Call &call) {
    d.transport().watch(call.client);
    return {{"ok", true}, {"event", "watching"}};
}

json cancel(Daemon &d, const Call &) {
    if (!d.busy())
        return refusal("no scan is running");
    d.cancel();
    return reply({{"cancelling", d.last_id()}});
}

json result(Daemon &d, const Call &) {
    const json last = d.last_result();
    if (last.is_null())
        return refusal("no scan has finished yet");
    return reply({{"result", last}});
}

Registration watch_reg({"watch", false, std::nullopt, watch});
Registration cancel_reg({"cancel", false, std::nullopt, cancel});
Registration result_reg({"result", false, std::nullopt, result});

} // namespace
