// The staged output folder of the commands (output_folder.hpp).
#include "output_folder.hpp"

#include <fstream>

namespace tribo::app {
namespace fs = std::filesystem;

OutputFolder::OutputFolder(const fs::path& target, std::vector<std::string> outputs, Layout layout)
    : target_(target), path_(target / layout.staging), outputs_(std::move(outputs)), layout_(std::move(layout)) {
  std::error_code ec;
  made_target_ = !fs::exists(target_, ec);
  if (made_target_ && !layout_.create_target)
    throw InputError("output folder '" + target_.string() + "' is not writable (no such folder)");
  if (layout_.create_target) fs::create_directories(target_, ec);
  if (!ec) fs::remove_all(path_, ec);
  if (!ec) fs::create_directories(path_, ec);
  std::ofstream probe(path_ / "probe");
  if (ec || !probe)
    throw InputError("output folder '" + target_.string() + "' is not writable" + (ec ? " (" + ec.message() + ")" : ""));
  probe.close();
  fs::remove(path_ / "probe", ec);
}

OutputFolder::~OutputFolder() {
  std::error_code ec;
  if (layout_.remove_staging) fs::remove_all(path_, ec);
  if (!committed_ && made_target_ && layout_.remove_made_target_on_failure) fs::remove(target_, ec);  // only when empty
}

void OutputFolder::Commit(const std::function<void()>& after_move) {
  std::error_code ec;
  std::vector<std::string> stale;
  for (const auto& name : outputs_)
    if (!fs::exists(path_ / name, ec)) stale.push_back(name);
  if (!layout_.marker.empty()) {
    std::ofstream marker(target_ / layout_.marker);
    for (const auto& name : stale) marker << name << "\n";
    marker.close();
    if (!marker) throw InputError((target_ / layout_.marker).string() + ": cannot write");
  } else {
    for (const auto& name : stale) fs::remove(target_ / name, ec);
  }
  MoveIn(target_, layout_, after_move);
  committed_ = true;
}

bool OutputFolder::FinishInterruptedCommit(const fs::path& target, const Layout& layout,
                                           const std::function<void()>& after_move) {
  std::error_code ec;
  if (layout.marker.empty() || !fs::exists(target / layout.marker, ec)) return false;
  MoveIn(target, layout, after_move);
  return true;
}

void OutputFolder::MoveIn(const fs::path& target, const Layout& layout, const std::function<void()>& after_move) {
  std::error_code ec;
  const fs::path staging = target / layout.staging;
  const bool marked = !layout.marker.empty() && fs::exists(target / layout.marker, ec);
  if (marked) {
    std::ifstream marker(target / layout.marker);
    for (std::string name; std::getline(marker, name);)
      if (!name.empty()) fs::remove(target / name, ec);
  }
  for (const auto& entry : fs::directory_iterator(staging, ec)) {
    const std::string name = entry.path().filename().string();
    std::error_code move;
    fs::rename(entry.path(), target / name, move);
    if (move)
      throw CommitFailure("cannot move " + name + " into '" + target.string() + "': " + move.message(), move.message());
  }
  if (after_move) after_move();
  if (marked) fs::remove(target / layout.marker, ec);
}

void WriteFileWhole(const fs::path& path, const std::string& text) {
  OutputFolder::Layout layout;
  layout.staging = ".";  // built in steps: GCC 12 misreports "." + s + ".partial" (-Wrestrict)
  layout.staging += path.filename().string();
  layout.staging += ".partial";
  layout.create_target = false;
  OutputFolder folder(path.has_parent_path() ? path.parent_path() : fs::path("."), {}, layout);
  WriteText(folder.File(path.filename().string()), text);
  folder.Commit();
}

void WriteText(const fs::path& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  out.flush();
  if (!out) throw InputError("cannot write " + path.string());
}

}  // namespace tribo::app
