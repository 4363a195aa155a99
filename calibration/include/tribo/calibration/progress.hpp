// How the calibration loop tells its caller how far its long runs are (the
// tribocal program draws a bar on stderr): a task begins with a label and a
// total, is updated with the part done, and ends. The loop itself prints nothing.
#pragma once

#include <cstdint>
#include <string>
#include <utility>

namespace tribo::calibration {

class Progress {
 public:
  virtual ~Progress() = default;
  virtual void Begin(const std::string& label, double total) = 0;
  virtual void Update(double done) = 0;
  virtual void End() = 0;
};

// A Progress that shows nothing.
class NoProgress : public Progress {
 public:
  void Begin(const std::string&, double) override {}
  void Update(double) override {}
  void End() override {}
};

// Runs `run(on_steps)` as one task `label`, where on_steps(done, total)
// is the step callback a bed run takes (SimulateChargeSeries): the task's
// part done is done / total.
template <class Run>
auto WithProgress(Progress& progress, const std::string& label, Run&& run) {
  progress.Begin(label, 1.0);
  auto result = std::forward<Run>(run)([&](std::int64_t done, std::int64_t total) {
    progress.Update(static_cast<double>(done) / static_cast<double>(total));
  });
  progress.End();
  return result;
}

}  // namespace tribo::calibration
