#include "pthead/daemon/threads.h"

#include <sys/resource.h>
#include <unistd.h>

namespace pthead::daemon {

void LowerThisThreadsPriority() {
  (void)::setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), 10);
}

}  // namespace pthead::daemon
