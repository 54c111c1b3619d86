// Thread priorities inside the daemon.
#pragma once

namespace pthead::daemon {

// Makes the calling thread yield to the IO thread (nice 10): hardware work
// and number crunching must not slow `status` down. Refused under systemd's
// SystemCallFilter (EPERM), which is harmless.
void LowerThisThreadsPriority();

}  // namespace pthead::daemon
