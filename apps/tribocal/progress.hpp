// A progress bar with an estimate of the time left, on stderr: redrawn in
// place on a terminal, a line per 10 % otherwise (logs, CI).
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "tribo/calibration/progress.hpp"

namespace tribo::app {

class ProgressBar {
 public:
  // `done_at_start`: the part done before this process (a resumed run);
  // the time left is estimated from this process's own rate.
  ProgressBar(std::string label, double total, bool enabled, double done_at_start = 0.0);
  // `done` in the same unit as `total` (simulated seconds here).
  void Update(double done);
  void Finish();

 private:
  std::string label_;
  double total_;
  double done_at_start_;
  bool enabled_;
  bool terminal_;
  int last_decile_ = -1;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

std::string FormatDuration(double seconds);

// The calibration loop's progress (calibration::Progress) as one bar per task.
class ProgressBars : public calibration::Progress {
 public:
  explicit ProgressBars(bool enabled) : enabled_(enabled) {}
  void Begin(const std::string& label, double total) override;
  void Update(double done) override;
  void End() override;

 private:
  bool enabled_;
  std::unique_ptr<ProgressBar> bar_;
};

}  // namespace tribo::app
