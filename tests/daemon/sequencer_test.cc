// The sequencer and the planner on their own, over the simulated head (four
// times as fast) and a store in a folder of the test's: no service, no
// socket. The daemon's tests run them end to end; these pin what each
// promises in its header.
#include "pthead/daemon/sequencer.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <filesystem>

#include "pthead/daemon/planner.h"
#include "pthead/daemon/store.h"
#include "test_support.h"

namespace pthead::daemon {
namespace {

namespace fs = std::filesystem;

class SequencerTest : public test::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    auto c = LoadConfig(std::string(PTHEAD_SOURCE_DIR) + "/config/sim-head.json");
    ASSERT_TRUE(c.ok()) << c.error().message;
    config_ = *c;
    config_.sim.pan_tilt.time_scale = 4;
    config_.sim.camera.time_scale = 4;
    config_.sequence.settle_ms = 60;
    auto devices = Devices::Open(config_);
    ASSERT_TRUE(devices.ok()) << devices.error().message;
    auto head = Head::Start(std::move(*devices), config_);
    ASSERT_TRUE(head.ok()) << head.error().message;
    head_ = std::move(*head);
    auto store = Store::Open(dir_ / "state");
    ASSERT_TRUE(store.ok()) << store.error().message;
    store_.emplace(std::move(*store));
  }
  void TearDown() override {
    head_.reset();
    store_.reset();
    TempDirTest::TearDown();
  }

  drivers::Steps Where() {
    auto lease = head_->Acquire({Activity::kMove});
    EXPECT_TRUE(lease.ok());
    auto at = head_->Position(*lease);
    EXPECT_TRUE(at.ok()) << at.error().message;
    return at.ok() ? *at : drivers::Steps{};
  }

  Result<SequenceResult> Run(const SequenceSpec& spec, const Sequencer::OnProgress& progress) {
    auto lease = head_->Acquire({Activity::kJob, 1});
    if (!lease) return lease.error();
    Sequencer sequencer(*head_, *store_, config_.chart);
    return sequencer.Run(*lease, spec, progress, cancel_, stay_);
  }

  Config config_;
  std::unique_ptr<Head> head_;
  std::optional<Store> store_;
  std::atomic<bool> cancel_{false}, stay_{false};
};

TEST_F(SequencerTest, RunsThePapersSequenceInItsStagesAndReturnsTheHead) {
  const drivers::Steps start = Where();
  std::vector<Progress> seen;
  auto run = Run(SequenceSpec(config_.sequence), [&](const Progress& p) { seen.push_back(p); });
  ASSERT_TRUE(run.ok()) << run.error().message;

  // Every stage reported once, in order, of the count SequenceStages gives.
  ASSERT_EQ(seen.size(), static_cast<size_t>(SequenceStages(3)));
  for (size_t i = 0; i < seen.size(); ++i) {
    EXPECT_EQ(seen[i].stage, static_cast<int>(i) + 1);
    EXPECT_EQ(seen[i].stages, SequenceStages(3));
    EXPECT_FALSE(seen[i].what.empty());
  }
  EXPECT_EQ(Where(), start);

  // The session was saved with its three views, the result is the truth's
  // within three of its own sigmas.
  EXPECT_TRUE(fs::is_regular_file(run->session / "session.json"));
  EXPECT_TRUE(fs::is_regular_file(run->session / "view-0.png"));
  EXPECT_EQ(run->calibration.solution.pan_tilt.size(), 3u);
  const calib::Solution& s = run->calibration.solution;
  const calib::Intrinsics& truth = config_.sim.scene.intrinsics;
  EXPECT_LE(std::abs(s.calibration.intrinsics.ku - truth.ku), 3 * s.stddev.intrinsics[0]);
  EXPECT_LE(std::abs(s.calibration.intrinsics.u0 - truth.u0), 3 * s.stddev.intrinsics[2]);
  // Current once the head was back.
  auto current = store_->Current();
  ASSERT_TRUE(current.ok()) << current.error().message;
  EXPECT_EQ(current->created, run->calibration.created);
}

TEST_F(SequencerTest, ACancelMidwayReturnsTheHeadAndSavesNothing) {
  const drivers::Steps start = Where();
  auto run = Run(SequenceSpec(config_.sequence), [&](const Progress& p) {
    if (p.stage == 3) cancel_ = true;  // moving to the second view
  });
  ASSERT_FALSE(run.ok());
  EXPECT_EQ(run.error().code, ErrorCode::kCancelled) << run.error().message;
  EXPECT_NE(run.error().message.find("cancelled while"), std::string::npos) << run.error().message;
  EXPECT_EQ(Where(), start);
  EXPECT_TRUE(fs::is_empty(store_->dir() / "sessions")) << "a cancelled run saved a session";
  EXPECT_EQ(store_->Current().error().code, ErrorCode::kNotFound);
}

TEST_F(SequencerTest, AStayAfterAFailureLeavesTheHeadWhereItStopped) {
  const drivers::Steps start = Where();
  auto run = Run(SequenceSpec(config_.sequence), [&](const Progress& p) {
    if (p.stage == 3) {
      stay_ = true;  // a stop, as the service sets both
      cancel_ = true;
    }
  });
  ASSERT_FALSE(run.ok());
  EXPECT_EQ(run.error().code, ErrorCode::kCancelled);
  EXPECT_NE(Where(), start);
}

TEST_F(SequencerTest, RefusesAChartItDoesNotDetectBeforeMoving) {
  const drivers::Steps start = Where();
  config_.chart = calib::Chart{};
  config_.chart.type = calib::Chart::Type::kPoints;
  config_.chart.points = {{0, 0, 0}, {0.1, 0, 0}, {0, 0.1, 0}, {0.1, 0.1, 0}};
  int reported = 0;
  auto run = Run(SequenceSpec(config_.sequence), [&](const Progress&) { ++reported; });
  ASSERT_FALSE(run.ok());
  EXPECT_EQ(run.error().code, ErrorCode::kInvalidArgument) << run.error().message;
  EXPECT_EQ(reported, 0);
  EXPECT_EQ(Where(), start);
}

TEST_F(SequencerTest, ThePlannerPlansWithinTheHeadsReachAndPredictsThePapersSequence) {
  auto run = Run(SequenceSpec(config_.sequence), [](const Progress&) {});
  ASSERT_TRUE(run.ok()) << run.error().message;
  const drivers::Steps start = Where();

  auto range = RangeOf(*head_, 0);
  ASSERT_TRUE(range.ok()) << range.error().message;
  EXPECT_LT(range->pan_min, range->pan_max);
  // Raised at the low ends by the approach (degrees), it may leave nothing.
  auto none = RangeOf(*head_, 400);
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.error().code, ErrorCode::kLimit);

  PlanSpec spec;
  spec.views = 5;
  spec.settle_s = 0.06;
  auto plan = PlanOnHead(*head_, config_.chart, run->calibration, start, spec);
  ASSERT_TRUE(plan.ok()) << plan.error().message;
  ASSERT_EQ(plan->planned.targets.size(), 5u);
  ASSERT_EQ(plan->planned.motions.size(), 4u);
  EXPECT_EQ(plan->planned.targets[0], start);
  for (const drivers::Steps& t : plan->planned.targets) {
    const calib::PanTilt a = AnglesOf(*head_, t);
    EXPECT_GE(a.pan_rad, range->pan_min - 1e-9);
    EXPECT_LE(a.pan_rad, range->pan_max + 1e-9);
    EXPECT_GE(a.tilt_rad, range->tilt_min - 1e-9);
    EXPECT_LE(a.tilt_rad, range->tilt_max + 1e-9);
  }
  // The paper's three views from the same start, and both predicted.
  ASSERT_EQ(plan->paper.targets.size(), 3u);
  EXPECT_EQ(plan->paper.targets[0], start);
  EXPECT_GT(plan->planned.stddev.intrinsics[0], 0);
  EXPECT_GT(plan->paper.stddev.intrinsics[0], 0);
  EXPECT_LT(plan->planned.stddev.intrinsics[0], plan->paper.stddev.intrinsics[0]);
  EXPECT_TRUE(plan->planned.seconds.has_value());
  // Planning never moves the head.
  EXPECT_EQ(Where(), start);
  const nlohmann::json j = ToJson(*plan, calib::KinematicsModel::kIdeal);
  EXPECT_EQ(j["views"], 5) << j.dump();
  EXPECT_EQ(j["paper"]["views"], 3) << j.dump();
}

}  // namespace
}  // namespace pthead::daemon
