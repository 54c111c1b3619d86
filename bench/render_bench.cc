// Time to render one 1280x960 frame of the simulated camera (target: under
// 50 ms), still and with motion blur.
#include <benchmark/benchmark.h>

#include "pthead/sim/camera.h"
#include "pthead/sim/scenarios.h"

namespace {

using namespace pthead;

void BM_RenderStill(benchmark::State& state) {
  const sim::Scene scene;
  sim::RenderOptions o;
  o.noise_sigma = 0.004;
  const auto T = scene.CameraFromWorld(calib::BaseFromRobot(0.02, 0.03));
  sim::RenderBuffers buffers;  // as the simulated camera keeps them
  for (auto _ : state) {
    auto img = sim::Render(scene, T, o, &buffers);
    benchmark::DoNotOptimize(img);
  }
}
BENCHMARK(BM_RenderStill)->Unit(benchmark::kMillisecond);

// A square chart filling most of the frame: more edges to supersample.
void BM_RenderLargeChart(benchmark::State& state) {
  sim::Scene scene;
  scene.chart.square_size_m = 0.08;
  scene.base_from_world.t = Eigen::Vector3d(-0.32, -0.2, 1.0);
  sim::RenderOptions o;
  const auto T = scene.CameraFromWorld(calib::Rigid::Identity());
  sim::RenderBuffers buffers;
  for (auto _ : state) {
    auto img = sim::Render(scene, T, o, &buffers);
    benchmark::DoNotOptimize(img);
  }
}
BENCHMARK(BM_RenderLargeChart)->Unit(benchmark::kMillisecond);

// A frame of the simulated camera exposed during a move (motion blur).
void BM_CameraFrameDuringMove(benchmark::State& state) {
  auto now = std::make_shared<std::int64_t>(1'000'000'000);
  auto clock = [now] { return *now; };
  sim::SimPanTiltUnit unit(sim::SimPanTiltConfig{}, clock);
  (void)unit.Open();
  sim::SimCamera camera(sim::SimCameraConfig{}, sim::Scene{}, sim::RenderOptions{}, unit, clock,
                        [now](std::int64_t t) { *now = std::max(*now, t); });
  (void)camera.Start();
  for (auto _ : state) {
    (void)unit.MoveTo({*unit.Position() == drivers::Steps{0, 0} ? 1500 : 0, 0});
    *now += 300'000'000;
    auto frame = camera.FrameAfter(*now, std::chrono::milliseconds(100));
    benchmark::DoNotOptimize(frame);
    *now += 2'000'000'000;
  }
}
BENCHMARK(BM_CameraFrameDuringMove)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
