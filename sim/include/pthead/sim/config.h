// The simulated head's ground truth from the daemon's config file: the
// "sim" member and the top-level "chart" (docs/config.md lists every key).
#pragma once

#include <nlohmann/json.hpp>
#include <string_view>

#include "pthead/result.h"
#include "pthead/sim/camera.h"
#include "pthead/sim/pan_tilt.h"
#include "pthead/sim/ptu_firmware.h"
#include "pthead/sim/scene.h"

namespace pthead::sim {

struct SimConfig {
  Scene scene;
  RenderOptions render;
  SimPanTiltConfig pan_tilt;
  SimCameraConfig camera;
  FirmwareConfig firmware;  // its unit is pan_tilt
};

// `where` names the file, for errors ("head.json: $.sim.intrinsics.ku: ...").
Result<SimConfig> SimConfigFromJson(const nlohmann::json& config, std::string_view where);

}  // namespace pthead::sim
