// Progress bar with time-left estimate for long simulations (progress.hpp).
#include "progress.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>

namespace tribo::app {

std::string FormatDuration(double seconds) {
  char buffer[32];
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const long s = std::lround(seconds);
  if (s < 60) std::snprintf(buffer, sizeof buffer, "%lds", s);
  else if (s < 3600) std::snprintf(buffer, sizeof buffer, "%ldm%02lds", s / 60, s % 60);
  else std::snprintf(buffer, sizeof buffer, "%ldh%02ldm", s / 3600, (s % 3600) / 60);
  return buffer;
}

ProgressBar::ProgressBar(std::string label, double total, bool enabled, double done_at_start)
    : label_(std::move(label)), total_(total), done_at_start_(done_at_start), enabled_(enabled),
      terminal_(isatty(2) == 1),
      start_(std::chrono::steady_clock::now()), last_draw_(start_) {}

void ProgressBar::Update(double done) {
  if (!enabled_ || total_ <= 0) return;
  const auto now = std::chrono::steady_clock::now();
  const double fraction = std::min(1.0, done / total_);
  const int decile = static_cast<int>(fraction * 10);
  if (terminal_) {
    if (now - last_draw_ < std::chrono::milliseconds(250) && fraction < 1.0) return;
  } else if (decile == last_decile_) {
    return;
  }
  last_draw_ = now;
  last_decile_ = decile;
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double done_here = done - done_at_start_;
  const double left = done_here > 0 ? elapsed * (total_ - std::min(done, total_)) / done_here : NAN;
  constexpr int kWidth = 30;
  const int filled = static_cast<int>(fraction * kWidth);
  std::string bar(filled, '=');
  bar.resize(kWidth, ' ');
  std::fprintf(stderr, "%s%s [%s] %5.1f%%  elapsed %s  left %s%s", terminal_ ? "\r" : "",
               label_.c_str(), bar.c_str(), 100.0 * fraction, FormatDuration(elapsed).c_str(),
               FormatDuration(left).c_str(), terminal_ ? "   " : "\n");
  std::fflush(stderr);
}

void ProgressBar::Finish() {
  if (enabled_ && terminal_) std::fprintf(stderr, "\n");
}

void ProgressBars::Begin(const std::string& label, double total) {
  bar_ = std::make_unique<ProgressBar>(label, total, enabled_);
}

void ProgressBars::Update(double done) {
  if (bar_) bar_->Update(done);
}

void ProgressBars::End() {
  if (bar_) bar_->Finish();
  bar_.reset();
}

}  // namespace tribo::app
