// journald-friendly logging: one line per message on stderr with the syslog level as a "<N>"
// prefix (sd-daemon(3) convention), so journald records the priority; plain text elsewhere.
// Also the systemd notification protocol (sd_notify(3)) written directly to $NOTIFY_SOCKET.
#pragma once

#include <string>

namespace fringe::daemon {

enum Level { kErr = 3, kWarning = 4, kNotice = 5, kInfo = 6, kDebug = 7 };

void set_log_level(int level); // messages above it are dropped
void log(Level level, const std::string &message);

// Sends e.g. "READY=1\nSTATUS=idle" to $NOTIFY_SOCKET (abstract when it starts with '@').
// Returns false when there is no socket (not started by systemd) or the send failed.
bool sd_notify(const std::string &state);
// The watchdog interval systemd asks for ($WATCHDOG_USEC, for this $WATCHDOG_PID); 0 when none.
long long watchdog_usec();

} // namespace fringe::daemon
