#include <time.h>

#include <cmath>

#include "pthead/drivers/camera.h"
#include "pthead/drivers/pan_tilt_unit.h"

namespace pthead::drivers {

long StepsFromDegrees(double degrees, double step_deg) { return std::lround(degrees / step_deg); }

double DegreesFromSteps(long steps, double step_deg) {
  return static_cast<double>(steps) * step_deg;
}

std::int64_t MonotonicNowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

}  // namespace pthead::drivers
